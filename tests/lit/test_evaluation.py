"""Evaluation through Lightning's predict loop (``bevlab.lit.evaluation``): the job's
precision reaches the model, the counts are those of scoring every batch by hand, and
per-sequence counts add up across shards."""

import pytest
import torch

from bevlab.jobs import bev_grid, build_datamodule, build_task, evaluate
from bevlab.metrics import MaskedIoU, SequenceCounts, confusion_counts
from bevlab.models.baselines import LabelFreeBaselines
from tests.helpers import smoke_config


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("eval")
    cfg = smoke_config(tmp)
    dm = build_datamodule(cfg, "rendbev")
    dm.prepare_data()
    dm.setup("validate")
    torch.manual_seed(0)
    return cfg, dm, build_task(cfg, "rendbev")


def test_scores_are_every_batch_scored_by_hand(job):
    cfg, dm, task = job
    res = evaluate(cfg, dm, task, "val")
    C, ml = len(cfg.dataset.class_names), cfg.dataset.multilabel
    baselines = LabelFreeBaselines(bev_grid(cfg), C, ml, cfg.eval.unproj_coarse)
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


def test_the_jobs_precision_reaches_the_model(job):
    """The hand-written loop that ran after fit ignored trainer.precision (and the
    devices); the predict loop runs the model under the job's autocast."""
    cfg, dm, task = job
    seen = []
    hook = task.model.register_forward_hook(lambda m, i, o: seen.append(o.dtype))
    try:
        cfg.trainer.precision = "bf16-mixed"
        res = evaluate(cfg, dm, task, "val")
    finally:
        hook.remove()
        cfg.trainer.precision = "32-true"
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
