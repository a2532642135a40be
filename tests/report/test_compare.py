"""Jobs compared on hand-made finished runs (``bevlab.report.compare``): values per class
group, differences paired on common seeds, baselines of plain runs and of recipes."""

import json

import pytest
from omegaconf import OmegaConf

from bevlab import runs
from bevlab.report import compare, ladder
from tests.helpers import finished_run

CLASSES = ["road", "car", "bus"]  # bus: no true cells, so not scored


def _job(tmp_path, name: str):
    return OmegaConf.create(
        {"paths": {"output_dir": str(tmp_path)}, "trainer": {"max_steps": 100}, "seed": 0,
         "name": name}
    )  # fmt: skip


def _block(road: float, car: float, jitter: list[float]) -> dict:
    """Per sequence: road and car at IoU ``road``/``car`` (+ the sequence's jitter) on 1000
    true cells each, no false positives; bus with no true cell and 50 false positives."""
    seqs = {}
    for i, j in enumerate(jitter):
        tp = [1000 * (road + j), 1000 * (car + j), 0.0]
        seqs[f"s{i}"] = [tp, [0.0, 0.0, 50.0], [1000 - tp[0], 1000 - tp[1], 0.0]]
    return {"classes": CLASSES, "samples": 8, "sequences": seqs}


def _run(cfg, seed, road, car, ipm=None):
    """A finished run of ``cfg`` at 100 steps, seed ``seed``, with these IoUs."""
    jitter = [0.0, 0.02, -0.02, 0.01, -0.01, 0.0]
    finished_run(cfg, 100, seed, [0.5])
    run_dir = runs.Run.of(ladder.at_budget(cfg, 100, seed)).path
    counts = {"val": _block(road, car, jitter)}
    if ipm:
        counts["baseline/IPM"] = _block(*ipm, jitter)
    (run_dir / "counts.json").write_text(json.dumps(counts))


def test_groups_baselines_and_a_paired_difference_on_common_seeds(tmp_path):
    a, b = _job(tmp_path, "a"), _job(tmp_path, "b")
    for seed in (0, 1):
        _run(a, seed, 0.50 + 0.01 * seed, 0.20, ipm=(0.30, 0.10))
    _run(b, 0, 0.40, 0.20)
    ra, rb = compare.job_rung(a, records=None), compare.job_rung(b, records=None)
    assert ra.seeds == [0, 1] and rb.seeds == [0]
    v = compare.values(ra)
    assert v["mIoU"].point == pytest.approx(35.25)  # road 50.5, car 20 (bus not scored)
    assert (v["layout"].point, v["objects"].point) == pytest.approx((50.5, 20.0))
    lo, hi = v["layout"].interval()
    assert lo < 50.5 < hi  # sequences and seeds vary
    ipm = compare.minus_baselines(ra)["baseline/IPM"]
    assert (ipm["layout"].point, ipm["objects"].point) == pytest.approx((20.5, 10.0))
    diff, n = compare.minus(ra, rb)
    assert n == 1  # seed 0 with seed 0 only
    assert diff["layout"].point == pytest.approx(10.0)
    assert diff["objects"].interval() == pytest.approx((0.0, 0.0))  # paired: same draws
    text = "\n".join(compare.lines(ra, rb))
    assert "| job | 2 seeds | 35.25 [" in text
    assert "| job minus baseline/IPM | 2 seeds | +15.25 [" in text
    assert "| job minus other | 1 seed | +5.00 [" in text


def test_jobs_on_other_classes_cannot_be_compared_and_a_missing_job_is_named(tmp_path):
    a, b = _job(tmp_path, "a"), _job(tmp_path, "b")
    _run(a, 0, 0.5, 0.2)
    _run(b, 0, 0.5, 0.2)
    rb = compare.job_rung(b, records=None)
    rb.classes = ["road", "truck", "bus"]
    with pytest.raises(ValueError, match="other val sequences or classes"):
        compare.minus(compare.job_rung(a, records=None), rb)
    with pytest.raises(ValueError, match="no finished seed 0 of the job at 100 steps"):
        compare.job_rung(_job(tmp_path, "c"), records=None)


def test_a_recipes_baselines_are_its_last_stages():
    cfg = OmegaConf.create({"stages": {"pretrain": [], "finetune": []}})
    data = dict.fromkeys(["val", "pretrain/baseline/IPM", "finetune/baseline/IPM", "finetune/val"])
    assert ladder.baseline_prefixes(cfg, data) == {"baseline/IPM": "finetune/baseline/IPM"}
    plain = OmegaConf.create({"trainer": {"max_steps": 1}})
    assert ladder.baseline_prefixes(plain, {"val": 0, "baseline/IPM": 0}) == {
        "baseline/IPM": "baseline/IPM"
    }


def test_the_command_names_the_job_it_did_not_find(tmp_path):
    with pytest.raises(SystemExit, match="bevlab-train trainer.max_steps=7 .*at 7 steps"):
        compare.main(
            ["--records", str(tmp_path), "trainer.max_steps=7", f"paths.output_dir={tmp_path}"]
        )


def test_one_seeds_rows_alone(tmp_path):
    a, b = _job(tmp_path, "a"), _job(tmp_path, "b")
    for seed in (0, 1):
        _run(a, seed, 0.50 + 0.01 * seed, 0.20, ipm=(0.30, 0.10))
        _run(b, seed, 0.40 + 0.03 * seed, 0.20)
    ra, rb = (compare.only_seeds(compare.job_rung(j, records=None), [1]) for j in (a, b))
    assert ra.seeds == [1] and len(ra.counts) == len(ra.baselines["baseline/IPM"]) == 1
    assert compare.values(ra)["layout"].point == pytest.approx(51.0)
    assert compare.minus_baselines(ra)["baseline/IPM"]["layout"].point == pytest.approx(21.0)
    diff, n = compare.minus(ra, rb)
    assert n == 1 and diff["layout"].point == pytest.approx(8.0)  # seed 1's 51 minus its 43
    with pytest.raises(ValueError, match=r"seeds \[2\] have not finished \(finished: \[0, 1\]\)"):
        compare.only_seeds(compare.job_rung(a, records=None), [2])
