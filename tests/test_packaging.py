"""An installed bevlab runs its recipes from any directory: the wheel holds the configs
(``bevlab/conf``, Hydra's search path inside the package), the sweep specs, ``py.typed``
and the console scripts."""

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_a_wheel_runs_bevlab_train_from_an_empty_directory(tmp_path):
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--quiet"]
    subprocess.run(
        [*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(tmp_path / "dist"), str(ROOT)],
        check=True, capture_output=True, timeout=300,
    )  # fmt: skip
    (wheel,) = (tmp_path / "dist").glob("bevlab-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for member in ("bevlab/conf/train.yaml", "bevlab/conf/dataset/datamodule/synthetic.yaml",
                   "bevlab/conf/experiment/nuscenes_5pct.yaml", "bevlab/sweep/specs/hparams.yaml",
                   "bevlab/py.typed"):  # fmt: skip
        assert member in names, member
    site = tmp_path / "site"
    subprocess.run(
        [*pip, "install", "--no-deps", "--target", str(site), str(wheel)],
        check=True, capture_output=True, timeout=300,
    )  # fmt: skip
    empty = tmp_path / "empty"
    empty.mkdir()
    # the wheel's bevlab before the checkout's editable one
    env = {**os.environ, "PYTHONPATH": str(site)}
    where = subprocess.run(
        [sys.executable, "-c", "import bevlab; print(bevlab.__file__)"],
        env=env, cwd=empty, capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert where.stdout.strip().startswith(str(site))
    out = subprocess.run(
        [str(site / "bin" / "bevlab-train"), "profile=smoke", "trainer.max_steps=2",
         "trainer.ckpt_every=1", "trainer.curve_every=1"],
        env=env, cwd=empty, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    (metrics,) = (empty / "outputs" / "runs").rglob("metrics.json")  # the run store
    assert '"step": 2' in metrics.read_text()
