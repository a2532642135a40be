"""docs/extending.md's four examples (a dataset, a loss, a renderer, a model) are complete:
each file of the page is written out and they train together on the smoke profile."""

import re
from pathlib import Path

import pytest

from bevlab.jobs import build_job, check_job, train
from tests.helpers import smoke_cache, smoke_config

ROOT = Path(__file__).resolve().parents[1]
FILE = re.compile(r'```(python|yaml) title="([^"]+)"\n(.*?)```', re.S)


def test_the_worked_examples_train_together(tmp_path, monkeypatch):
    files = FILE.findall((ROOT / "docs" / "extending.md").read_text())
    assert {name for _, name, _ in files} == {
        "folder_world.py", "dataset/folder_world.yaml", "focal.py", "loss/focal.yaml",
        "ground_plane.py", "renderer/ground_plane.yaml", "ground_sampling.py",
        "model/ground_sampling.yaml",
    }  # fmt: skip
    for kind, name, text in files:
        path = tmp_path / ("modules" if kind == "python" else "conf") / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    world = smoke_config(tmp_path, cache=smoke_cache())
    dm = build_job(world, network=False).datamodule  # the user's data on disk
    dm.prepare_data()
    monkeypatch.syspath_prepend(str(tmp_path / "modules"))
    monkeypatch.setenv("FOLDER_WORLD", str(dm.root))
    search = [f"hydra.searchpath=[file://{tmp_path / 'conf'}]", "dataset=folder_world"]
    # no loss/folder_world.yaml: the job names the key and the choices, before any work
    with pytest.raises(ValueError, match=r"loss.terms: dataset 'folder_world' has no loss"):
        check_job(smoke_config(tmp_path, search))
    cfg = smoke_config(
        tmp_path, [*search, "loss=focal", "renderer=ground_plane", "model=ground_sampling"]
    )
    run = tmp_path / "run"
    run.mkdir()
    m = train(cfg, run)
    assert m["step"] == 4 and "val/IoU/car" in m and "baseline/IPM/mIoU" in m
    targets = (cfg.dataset.datamodule._target_, cfg.loss.terms.focal.term._target_,
               cfg.renderer._target_, cfg.model._target_)  # fmt: skip
    assert targets == ("folder_world.FolderWorld", "focal.FocalLoss",
                       "ground_plane.GroundPlaneRenderer", "ground_sampling.GroundSamplingNet")  # fmt: skip
