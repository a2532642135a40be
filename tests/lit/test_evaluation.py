"""Evaluation through Lightning's predict loop (``bevlab.lit.evaluation``): the job's
precision reaches the model, the counts are those of scoring every batch by hand, and
per-sequence counts add up across shards."""

import pytest
import torch

from bevlab.jobs import build_job, evaluate
from bevlab.metrics import MaskedIoU, SequenceCounts, confusion_counts
from bevlab.models.baselines import LabelFreeBaselines
from tests.helpers import smoke_cache, smoke_config


def prepared(tmp, overrides=()):
    """A smoke RendBEV job, its validation split set up."""
    job = build_job(smoke_config(tmp, overrides, cache=smoke_cache()))
    job.datamodule.prepare_data()
    job.datamodule.setup("validate")
    return job


@pytest.fixture(scope="module")
def tmp(tmp_path_factory):
    return tmp_path_factory.mktemp("eval")


def test_scores_are_every_batch_scored_by_hand(tmp):
    job = prepared(tmp)
    dm, task, space = job.datamodule, job.bev_task, job.space
    res = evaluate(job, "val")
    C, ml = space.num_classes, space.multilabel
    baselines = LabelFreeBaselines(space.grid, C, ml, job.cfg.eval.unproj_coarse)
    meters = {k: MaskedIoU(C, ml) for k in ("model", *baselines.names)}
    samples = 0
    task.model.eval()
    with torch.no_grad():
        for batch in dm.split_dataloader("val"):
            preds = {"model": task.model(batch["image"], batch["K"], batch["T_bev_cam"])}
            preds.update(baselines(batch))
            for k, p in preds.items():
                meters[k].update(p, batch["bev_target"], batch["bev_valid"])
            samples += len(batch["meta"])
    assert set(res) == set(meters)
    for k, m in meters.items():
        want = m.compute()
        assert torch.equal(res[k]["iou"], want["iou"]), k
        seq = res[k]["sequences"]
        assert seq.samples == samples == len(dm.val_set)
        tp = torch.stack(list(seq.counts.values())).sum(0)[0]
        assert torch.equal(tp, m.tp), k


def test_the_jobs_precision_reaches_the_model(tmp):
    """The hand-written loop that ran after fit ignored trainer.precision (and the
    devices); the predict loop runs the model under the job's autocast."""
    job = prepared(tmp, ["trainer.precision=bf16-mixed"])
    seen = []
    job.bev_task.model.register_forward_hook(lambda m, i, o: seen.append(o.dtype))
    res = evaluate(job, "val")
    assert seen and set(seen) == {torch.bfloat16}
    assert 0.0 <= float(res["model"]["miou"]) <= 1.0


def test_sequence_counts_of_shards_add_up():
    counts = confusion_counts(
        torch.randn(6, 3, 4, 4), torch.randint(0, 3, (6, 4, 4)), torch.ones(6, 4, 4, dtype=bool),
        multilabel=False,
    )  # fmt: skip
    seqs = ["a", "b", "a", "c", "b", "a"]
    whole, left, right = SequenceCounts(), SequenceCounts(), SequenceCounts()
    whole.update(counts, seqs)
    left.update(counts[:2], seqs[:2])
    right.update(counts[2:], seqs[2:])
    merged = SequenceCounts.merged([left, right])
    assert merged.samples == 6 and merged.counts.keys() == whole.counts.keys()
    assert all(torch.equal(merged.counts[k], whole.counts[k]) for k in whole.counts)
    again = SequenceCounts.from_json(merged.as_json(["x", "y", "z"]))
    assert again.state() == merged.state()
