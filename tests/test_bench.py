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
