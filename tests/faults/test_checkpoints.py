"""The checkpoint a run ends with is the one it trained: ``last.ckpt`` at the last step
whatever ``trainer.ckpt_every``, one file only, a resume at any step (mid-epoch
included) reproduces the uninterrupted run, and a checkpoint is only ever loaded with
``weights_only=True``."""

import os
import subprocess
import sys

import lightning as L
import pytest
import torch
from torch.utils.data import DataLoader

from bevlab import runs
from bevlab.data.sampler import EpochShuffleSampler
from bevlab.jobs import train
from bevlab.lit.checkpointing import AtomicCheckpointIO
from tests.helpers import smoke_cache, smoke_config


def _cfg(tmp_path, overrides=()):
    """The smoke job writing under ``tmp_path``, on the shared smoke world (not modified here)."""
    return smoke_config(tmp_path, overrides, cache=smoke_cache())


def _step(path):
    return torch.load(path, map_location="cpu", weights_only=True)["global_step"]


class Crash(L.Callback):
    """Fails the run at the start of step ``at`` (a crash: no checkpoint is saved for it)."""

    def __init__(self, at: int):
        self.at = at

    def on_train_batch_start(self, trainer, *args):
        if trainer.global_step == self.at:
            raise RuntimeError("injected crash")


def test_last_ckpt_is_the_final_step_and_the_only_file(tmp_path):
    run = tmp_path / "r"
    train(_cfg(tmp_path, ["trainer.max_steps=3"]), run)  # ckpt_every=2
    ckpts = sorted(p.name for p in (run / "checkpoints").iterdir())
    assert ckpts == ["last.ckpt"], ckpts
    # what resuming reads: the whole Lightning checkpoint (optimiser, schedule, loops,
    # datamodule position, random states) under weights_only=True
    ck = AtomicCheckpointIO().load_checkpoint(run / "checkpoints" / "last.ckpt")
    assert ck["global_step"] == 3 and "rng" in ck and "optimizer_states" in ck
    # rerunning the finished command trains nothing more and adds no file
    m = train(_cfg(tmp_path, ["trainer.max_steps=3"]), run)
    assert m["step"] == 3
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["last.ckpt"]


def test_finetune_starts_from_the_final_pretraining_step(tmp_path):
    cfg = _cfg(
        tmp_path, ["+experiment=nuscenes_5pct", "dataset=synthetic_nuscenes", "trainer.max_steps=3"]
    )
    train(cfg, tmp_path / "recipe")
    # the pretraining trains in its stable directory under the output folder
    pre = runs.stage_dir(tmp_path / "recipe", "pretrain") / "checkpoints"
    assert sorted(p.name for p in pre.iterdir()) == ["last.ckpt"]
    assert _step(pre / "last.ckpt") == 3
    ft = (tmp_path / "recipe" / "finetune" / "config.yaml").read_text()
    assert f"init_ckpt: {pre / 'last.ckpt'}" in ft


def test_a_mid_epoch_resume_reproduces_the_uninterrupted_run(tmp_path):
    # smoke: 8 training samples, batch 2 -> 4 steps an epoch; checkpoints every 2 steps;
    # one data worker and a resume in the second epoch (a worker draws its indices
    # before Lightning sets the epoch: test_a_resumed_sampler_...)
    over = ["trainer.max_steps=8", "data.num_workers=1"]
    ref = train(_cfg(tmp_path, over), tmp_path / "ref")
    run = tmp_path / "crashed"
    with pytest.raises(RuntimeError, match="injected crash"):
        train(_cfg(tmp_path, over), run, callbacks=[Crash(at=7)])
    assert _step(run / "checkpoints" / "last.ckpt") == 6  # mid-epoch, epoch 1
    resumed = train(_cfg(tmp_path, over), run)
    assert resumed["step"] == 8
    assert resumed["resumed_at"] == [6] and "resumed_at" not in ref  # the record says so
    for k in ("val/mIoU", "val/IoU/drivable_area", "val/IoU/car", "val/IoU/walkway"):
        assert ref[k] == resumed[k], f"{k}: uninterrupted {ref[k]} vs resumed {resumed[k]}"
    a = torch.load(tmp_path / "ref" / "checkpoints" / "last.ckpt", weights_only=True)
    b = torch.load(run / "checkpoints" / "last.ckpt", weights_only=True)
    for k, v in a["state_dict"].items():
        assert torch.equal(v, b["state_dict"][k]), k


@pytest.mark.parametrize("consumed", [4, 8])  # mid-epoch; the epoch finished
def test_a_resumed_sampler_starts_where_training_stopped_with_a_data_worker(consumed):
    # Lightning makes a resumed run's first iterator, then sets the epoch; a worker's
    # iterator has drawn its first indices by then
    sampler = EpochShuffleSampler(8, seed=3)
    sampler.resume(1, consumed, per_epoch=8)
    loader = DataLoader(
        range(8), batch_size=2, sampler=sampler, num_workers=1, persistent_workers=True
    )
    batches = iter(loader)
    sampler.set_epoch(1 if consumed < 8 else 2)
    got = torch.cat(list(batches)).tolist()
    order = EpochShuffleSampler(8, seed=3).order
    assert got == (order(1)[consumed:] if consumed < 8 else order(2))


PAYLOAD = """
import os, sys, torch
class Payload:
    def __reduce__(self):
        return (os.system, (f"touch {sys.argv[2]}",))
torch.save({"state_dict": {}, "x": Payload()}, sys.argv[1])
"""


def test_a_pickle_payload_as_last_ckpt_is_refused_not_run(tmp_path):
    cfg = _cfg(tmp_path, ["trainer.max_steps=2"])
    run = tmp_path / "r"
    (run / "checkpoints").mkdir(parents=True)
    marker = tmp_path / "payload_ran"
    subprocess.run(
        [sys.executable, "-c", PAYLOAD, str(run / "checkpoints" / "last.ckpt"), str(marker)],
        check=True,
    )
    os.environ["TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD"] = "1"  # torch would unpickle anything
    try:
        with pytest.raises(ValueError, match="not a checkpoint bevlab can load safely"):
            train(cfg, run)
    finally:
        del os.environ["TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD"]
    assert not marker.exists(), "the pickled payload ran"
