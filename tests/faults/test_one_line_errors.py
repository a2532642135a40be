"""Bad files the entry points meet, each one line naming the file, exit 2, no traceback
(issue 37, item 9): checkpoints that are torn, pickled payloads, tensors or directories;
a truncated world PNG; ``world.generate`` given a file as root or 0 frames; a run folder
whose saved ``config.yaml`` is torn or empty, or whose ``curve.json`` has a point without
a step."""

import json
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from bevlab.config import check_same_run
from bevlab.lit.curve import read_points
from bevlab.models.weights import read_checkpoint
from tests.helpers import run_script, smoke_cache, smoke_config

ROOT = Path(__file__).resolve().parents[2]


class Payload:
    def __reduce__(self):
        return (os.system, ("echo ran",))


def _checkpoints(tmp_path) -> dict[str, tuple[Path, str]]:
    torn = tmp_path / "torn.ckpt"
    torch.save({"state_dict": {"model.w": torch.zeros(2)}}, torn)
    torn.write_bytes(torn.read_bytes()[:40])
    tensor = tmp_path / "tensor.ckpt"
    torch.save(torch.zeros(3), tensor)
    payload = tmp_path / "payload.ckpt"
    with open(payload, "wb") as f:
        pickle.dump({"state_dict": Payload()}, f)
    folder = tmp_path / "folder.ckpt"
    folder.mkdir()
    return {
        "torn": (torn, "not a readable checkpoint, torn or not a torch file"),
        "tensor": (tensor, "holds a Tensor, expected a checkpoint"),
        "payload": (payload, "refused: it holds objects other than tensors"),
        "folder": (folder, "a directory; expected a checkpoint file"),
        "missing": (tmp_path / "none.ckpt", "no such checkpoint file"),
    }


@pytest.mark.parametrize("case", ["torn", "tensor", "payload", "folder", "missing"])
def test_a_bad_checkpoint_file_is_named(tmp_path, case):
    path, message = _checkpoints(tmp_path)[case]
    with pytest.raises((ValueError, FileNotFoundError), match=message) as e:
        read_checkpoint(path)
    assert str(e.value).startswith(str(path))


def _one_line(r, prog: str, *parts: str) -> str:
    assert r.returncode == 2, r.stderr[-3000:]
    err = r.stderr.strip().splitlines()
    assert "Traceback" not in r.stderr and err[-1].startswith(f"{prog}: "), r.stderr[-3000:]
    assert all(p in err[-1] for p in parts), err[-1]
    return err[-1]


@pytest.mark.slow
def test_finetune_and_eval_from_a_torn_checkpoint_are_one_line(tmp_path):
    path, message = _checkpoints(tmp_path)["torn"]
    common = [
        "profile=smoke",
        f"paths.output_dir={tmp_path}/out",
        f"paths.cache_dir={smoke_cache()}",
    ]
    r = run_script(
        "train.py", *common, "mode=finetune", f"init_ckpt={path}", "ablation.label_fraction=0.5"
    )
    _one_line(r, "train", str(path), message)
    r = run_script("eval.py", *common, f"ckpt_path={path}")
    _one_line(r, "eval", str(path), message)


@pytest.mark.slow
def test_a_truncated_world_png_is_one_line(tmp_path):
    from bevlab.jobs import build_job

    dm = build_job(smoke_config(tmp_path, cache=smoke_cache()), network=False).datamodule
    dm.prepare_data()
    root = tmp_path / "world"
    shutil.copytree(dm.root, root)
    png = sorted(root.glob("train/*/rgb/000001.png"))[0]
    png.write_bytes(png.read_bytes()[: png.stat().st_size // 2])
    r = run_script(
        "train.py", "profile=smoke", f"paths.output_dir={tmp_path}/out", f"dataset.root={root}"
    )
    _one_line(r, "train", str(png), "truncated")


@pytest.mark.parametrize("case", ["root is a file", "no frames"])
def test_generate_refuses_a_file_as_root_and_zero_frames_in_one_line(tmp_path, case):
    afile = tmp_path / "afile"
    afile.write_text("")
    args = [f"root={afile}"] if case == "root is a file" else [
        f"root={tmp_path}/w", "dataset.world.frames=0"
    ]  # fmt: skip
    r = subprocess.run(
        [sys.executable, "-m", "bevlab.world.generate", "profile=smoke", *args],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    want = (str(afile), "is a file") if case == "root is a file" else ("frames >= 1",)
    _one_line(r, "generate", *want)


@pytest.mark.parametrize(
    "content", ["seed: 0\ntrainer: {max_steps: [4\n", ""], ids=["torn", "empty"]
)
def test_a_torn_or_empty_saved_config_keeps_the_folder(tmp_path, content):
    """The advice is to restore the file or move the folder away, never to delete it (that
    deletes the checkpoints)."""
    saved = tmp_path / "config.yaml"
    saved.write_text(content)
    with pytest.raises(ValueError, match="saved config is (unreadable|empty)") as e:
        check_same_run(OmegaConf.create({"seed": 0}), saved)
    assert str(saved) in str(e.value) and "move the folder away" in str(e.value)
    assert "deleting the folder would delete them" in str(e.value)


def test_a_curve_point_without_a_step_is_named(tmp_path):
    f = tmp_path / "curve.json"
    f.write_text(json.dumps({"points": [{"step": 2, "mIoU": 0.1}, {"mIoU": 0.2}]}))
    with pytest.raises(ValueError, match="point 1 has no integer 'step'") as e:
        read_points(f)
    assert str(f) in str(e.value)
    f.write_text("{torn")
    with pytest.raises(ValueError, match="unreadable learning curve"):
        read_points(f)


def test_a_user_experiment_that_is_not_yaml_is_one_line(tmp_path):
    """Hydra printed about 95 lines (its loader's traceback) for a YAML error in a user's
    experiment; bevlab-train names the file, the problem and where."""
    conf = tmp_path / "conf" / "experiment"
    conf.mkdir(parents=True)
    bad = conf / "mine.yaml"
    bad.write_text("# @package _global_\ntrainer:\n  max_steps: [4\nseed: 1\n")
    r = run_script(
        "train.py", "--config-dir", str(tmp_path / "conf"), "+experiment=mine", "profile=smoke",
        f"paths.output_dir={tmp_path}/out",
    )  # fmt: skip
    line = _one_line(r, "train", str(bad), "not valid YAML", "line 4, column 5")
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert line.startswith("train: ")


@pytest.mark.slow
def test_a_read_only_world_missing_a_sequence_is_one_line(tmp_path):
    """issue 37, item 9: generating the missing sequence into a read-only world names the
    file it could not write (it was a traceback from the worker process)."""
    from bevlab.jobs import build_job

    dm = build_job(smoke_config(tmp_path, cache=smoke_cache()), network=False).datamodule
    dm.prepare_data()
    root = tmp_path / "world"
    shutil.copytree(dm.root, root)
    meta = sorted(root.glob("train/*/meta.json"))[0]
    meta.unlink()
    r = subprocess.run(["mount", "--bind", "-o", "ro", str(root), str(root)], check=False)
    if r.returncode != 0:
        pytest.skip("cannot make a read-only folder here")
    try:
        r = subprocess.run(
            [sys.executable, "-m", "bevlab.world.generate", "profile=smoke", f"root={root}",
             "workers=1"],
            cwd=ROOT, capture_output=True, text=True, timeout=300,
        )  # fmt: skip
    finally:
        subprocess.run(["umount", str(root)], check=False, capture_output=True)
    _one_line(r, "generate", "Read-only file system", str(meta.parent))
