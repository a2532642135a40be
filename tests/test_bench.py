"""``make bench``'s report: each figure's target is data (``bench.report.TARGETS``), and the
table says whether it is met."""

from bevlab.bench.report import TARGETS, target_cell


def test_a_figure_is_marked_met_or_missed_by_its_target():
    assert TARGETS["world/frames_per_s"] == (">=", 25.0)
    assert target_cell({"world/frames_per_s": 30.0}, "world/frames_per_s") == ">= 25: met"
    assert target_cell({"world/frames_per_s": 20.0}, "world/frames_per_s") == ">= 25: missed"
    assert target_cell({"step/data_share": 0.06}, "step/data_share") == "<= 0.05: missed"
    assert target_cell({"options/bf16_vs_fp32": 0.7}, "options/bf16_vs_fp32") == "< 1: met"
    assert target_cell({"render/objects_vs_depth": 2.0}, "render/objects_vs_depth") == ""
    assert target_cell({}, "world/frames_per_s") == ""  # a figure that failed


def test_time_to_accuracy_reads_the_candidates_ladders_in_the_store(tmp_path, monkeypatch):
    """The headline: the default job's ladder at 500 and 1000 steps (2 seeds, 1000 gains
    0.1 points) gives 500 steps and its training minutes; a candidate with one rung is
    not measured, saying what was trained."""
    import json

    from bevlab import runs
    from bevlab.bench.networks import time_to_accuracy
    from bevlab.bench.report import headline
    from bevlab.report.ladder import at_budget
    from bevlab.sweep.trial import compose_train

    monkeypatch.chdir(tmp_path)  # the store: outputs/runs of the working directory
    seqs = {f"s{i}": v for i, v in enumerate((0.40, 0.42, 0.38))}

    def finish(overrides, steps, seed, shift, minutes):
        run = runs.Run.of(at_budget(compose_train(["profile=quick", *overrides]), steps, seed))
        run.path.mkdir(parents=True)
        counts = {
            q: [[1000 * (v + shift)], [0.0], [1000 * (1 - v - shift)]] for q, v in seqs.items()
        }
        (run.path / "counts.json").write_text(
            json.dumps({"val": {"classes": ["road"], "samples": 6, "sequences": counts}})
        )
        m = {"step": steps, "val/mIoU": 0.4 + shift, "curve/train_minutes": minutes}
        (run.path / "metrics.json").write_text(json.dumps(m))
        run.save_config()

    for seed in (0, 1):
        finish([], 500, seed, 0.0, 9.5)
        finish([], 1000, seed, 0.001, 19.0)
    finish(["+net=c1x1"], 500, 0, 0.0, 5.0)
    res = time_to_accuracy(tmp_path / "no-records")
    assert (res["tta/reference/steps"], res["tta/reference/minutes"]) == (500, 9.5)
    assert res["tta/reference/seeds"] == 2
    assert res["tta/c1x1/status"] == "no converged budget yet (trained: 500 (1 seed))"
    assert res["tta/c1x1_sum_ch32/status"] == "not trained"
    assert "500 steps, 9.5 training min (within 0.5 of 40.1; 2 seeds)" in headline(res)[0]
