"""Branching cool-downs (``bevlab.jobs.branches``): a branch of a warm-up / stable /
cool-down stem is the separate run of its budget, to the last bit, in that run's directory
of the store; a job that cannot branch is refused by name before any work."""

import json

import pytest
import torch

from bevlab import runs
from bevlab.config import config_hash
from bevlab.jobs import check_job, train
from bevlab.jobs.branches import branch_checkpoint, branch_config, branch_steps
from tests.helpers import smoke_cache, smoke_config

# a cool-down of half the budget: long enough at smoke sizes (a 1-step cool-down runs at
# the peak rate, as the stem does) for a branch taken at the wrong step to differ
WSD = ["+recipe=wsd_steps", "optim.scheduler.warmup_steps=1", "optim.scheduler.decay_fraction=0.5"]


def _cfg(tmp_path, overrides=()):
    return smoke_config(tmp_path, [*WSD, *overrides], cache=smoke_cache())


def _points(run_dir):
    return [
        (p["step"], p["mIoU"]) for p in json.loads((run_dir / "curve.json").read_text())["points"]
    ]


@pytest.mark.slow
def test_a_branch_is_the_separate_run_of_its_budget(tmp_path):
    # smoke: 4 steps an epoch, validation every 2; the 5-step branch starts at step 3
    # (mid-epoch), the 7-step one at step 4 (an epoch's end and a validation step)
    stem = _cfg(tmp_path, ["trainer.max_steps=9", "trainer.branches=[5,7]"])
    assert branch_steps(stem) == {5: 3, 7: 4}
    assert config_hash(stem) == config_hash(_cfg(tmp_path, ["trainer.max_steps=9"]))
    train(stem, tmp_path / "stem")
    for budget in (5, 7):
        assert branch_checkpoint(tmp_path / "stem", budget).is_file()
        branch = runs.Run.of(branch_config(stem, budget))
        separate = tmp_path / f"separate{budget}"
        ref = train(_cfg(tmp_path, [f"trainer.max_steps={budget}"]), separate)
        got = branch.metrics()
        assert got is not None and got["step"] == budget
        for k, v in ref.items():
            if k.startswith("val/"):
                assert got[k] == v, f"{budget} steps, {k}: separate {v}, branch {got[k]}"
        a = torch.load(separate / "checkpoints" / "last.ckpt", weights_only=True)
        b = torch.load(branch.path / "checkpoints" / "last.ckpt", weights_only=True)
        for k, v in a["state_dict"].items():
            assert torch.equal(v, b["state_dict"][k]), f"{budget} steps: {k}"
        assert _points(branch.path) == _points(separate)


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["+recipe=wsd", "trainer.branches=[2]"], "warmup_steps"),  # warm-up as a fraction
        (["trainer.branches=[2]"], "warmup_stable_decay"),  # the default cosine schedule
        ([*WSD, "trainer.max_steps=4", "trainer.branches=[4]"], "below trainer.max_steps=4"),
        (
            [*WSD, "optim.scheduler.warmup_steps=3", "trainer.max_steps=8", "trainer.branches=[3]"],
            "inside the 3-step warm-up",
        ),
        ([*WSD, "trainer=ddp", "trainer.max_steps=8", "trainer.branches=[4]"], "one process"),
    ],
)
def test_a_job_that_cannot_branch_is_refused_by_name(tmp_path, overrides, message):
    cfg = smoke_config(tmp_path, overrides, cache=smoke_cache())
    with pytest.raises(ValueError, match=f"trainer.branches.*{message}"):
        check_job(cfg)
