"""The learning curve: its points, its plateau figure, resuming, and that validating
during fit does not change what training computes."""

import json

import pytest
import torch

from bevlab.jobs import check_job, train, train_stage
from bevlab.lit.curve import plateau_gain
from tests.helpers import smoke_config


def test_plateau_gain_is_the_last_quarters():
    pts = [{"step": s, "mIoU": m} for s, m in ((50, 0.1), (100, 0.2), (150, 0.25), (200, 0.26))]
    assert plateau_gain(pts, 200) == pytest.approx(0.26 - 0.25)  # 150 <= 0.75 * 200
    assert plateau_gain(pts, 210) == pytest.approx(0.26 - 0.25)
    assert plateau_gain(pts[:1], 200) is None  # one point: no pair
    assert plateau_gain([{"step": 190, "mIoU": 0.3}], 200) is None  # none in the first 3/4
    assert plateau_gain([], 200) is None


def _weights(run):
    sd = torch.load(run / "checkpoints" / "last.ckpt", weights_only=True)["state_dict"]
    return {k: v for k, v in sd.items() if k.startswith("model.")}


def test_curve_points_minutes_and_final_without_changing_training(tmp_path, smoke_cache):
    runs = {}
    for every in (2, 0):
        run = tmp_path / f"every_{every}"
        run.mkdir()
        cfg = smoke_config(run, [f"trainer.curve_every={every}"], cache=str(smoke_cache))
        runs[every] = (run, train(cfg, run))
    (run, m), (bare, m0) = runs[2], runs[0]
    c = json.loads((run / "curve.json").read_text())
    assert [p["step"] for p in c["points"]] == [2, 4]
    assert (c["every"], c["samples"], c["max_steps"]) == (2, 2, 4)
    minutes = [p["minutes"] for p in c["points"]]
    assert 0 < minutes[0] <= minutes[1] <= c["final"]["minutes"]
    assert all(0.0 <= p["mIoU"] <= 1.0 and p["IoU"] for p in c["points"])
    assert c["final"]["step"] == 4 and c["final"]["mIoU"] == m["val/mIoU"]
    gain = c["points"][1]["mIoU"] - c["points"][0]["mIoU"]
    assert c["last_quarter_gain"] == pytest.approx(gain)
    assert m["curve/last_quarter_gain"] == pytest.approx(gain)
    # validating during fit draws nothing from training's random stream
    assert not (bare / "curve.json").exists() and "curve/last_quarter_gain" not in m0
    w, w0 = _weights(run), _weights(bare)
    assert all(torch.equal(w[k], w0[k]) for k in w)
    assert m["val/mIoU"] == m0["val/mIoU"]


def test_a_resumed_run_continues_its_curve(tmp_path, smoke_cache):
    run = tmp_path / "run"
    run.mkdir()
    train(smoke_config(run, ["trainer.curve_every=2"], cache=str(smoke_cache)), run)
    first = json.loads((run / "curve.json").read_text())["points"]
    # the same run trained on to step 6 (by hand: the run store keys 6 steps apart):
    # resumes from the checkpoint at step 4
    cfg6 = smoke_config(
        run, ["trainer.curve_every=2", "trainer.max_steps=6"], cache=str(smoke_cache)
    )
    train_stage(check_job(cfg6), run)
    c = json.loads((run / "curve.json").read_text())
    assert [p["step"] for p in c["points"]] == [2, 4, 6]
    assert c["points"][:2] == first
    assert c["points"][2]["minutes"] >= first[1]["minutes"]


def test_a_finished_run_evaluated_again_keeps_its_curve_and_epoch(tmp_path, smoke_cache):
    """A run rerun at its last step (its metrics.json lost, e.g. a torn write) trains
    nothing: its curve keeps the last step's point, and its epoch is the finished run's."""
    run = tmp_path / "run"
    run.mkdir()
    cfg = smoke_config(run, ["trainer.curve_every=2"], cache=str(smoke_cache))
    done = train(cfg, run)
    (run / "metrics.json").unlink()
    again = train(cfg, run)
    assert [p["step"] for p in json.loads((run / "curve.json").read_text())["points"]] == [2, 4]
    for key in ("curve/last_quarter_gain", "epoch", "step", "val/mIoU"):
        assert again[key] == done[key], key
