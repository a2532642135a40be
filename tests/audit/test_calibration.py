"""The calibration command: baselines beside the thesis' table, tolerances, refusals."""

import json

import pytest

from bevlab.audit import calibration
from tests.helpers import smoke_cache


def test_calibration_writes_the_table_and_exits_by_its_targets(tmp_path, capsys):
    args = [
        "profile=smoke", f"paths.root_dir={tmp_path}", f"paths.cache_dir={smoke_cache()}",
        "calibration.name=case",
    ]  # fmt: skip
    code = calibration.main(args)
    res = json.loads(
        (tmp_path / "reports" / "calibration" / "case" / "calibration.json").read_text()
    )
    assert code == (0 if res["targets_met"] else 1)
    assert res["table"] == "3.1" and set(res["methods"]) == {"IPM", "Depth Unproj."}
    ipm = res["methods"]["IPM"]
    assert ipm["thesis_mean"] == 6.6 and ipm["thesis"]["Driv."] == 56.7
    assert abs(ipm["mean"] - sum(ipm["iou"].values()) / 14) < 1e-9
    ok = abs(ipm["mean"] - 6.6) <= calibration.MEAN_POINTS
    assert ipm["within_tolerance"]["mean"] == ok
    for head, (lo, hi) in ipm["interval"].items():  # the bootstrap interval holds the point
        assert lo - 1e-9 <= ipm["iou"][head] <= hi + 1e-9
        assert (head in ipm["thesis_outside"]) == (not lo <= ipm["thesis"][head] <= hi)
    assert 0.0 <= res["moving_share"]["vehicles"] <= 1.0
    assert res["class_mix"]["car"] == 1.0 and res["nuscenes_class_mix"]["barrier"] > 0.3
    pv, depth = res["labeller"]["pv"], res["labeller"]["depth"]
    assert 0 < pv["miou"] <= 100 and 0 < depth["all"]["delta1"] <= 1
    out = capsys.readouterr().out
    assert "# synthetic_nuscenes beside Table 3.1 (held-out check)" in out
    assert "| IPM | thesis |" in out and "| IPM | 90 % |" in out


@pytest.mark.parametrize(
    "override, message",
    [
        (
            "dataset=synthetic_vssim",
            "the thesis has baseline numbers for ['kitti360', 'nuscenes'] only",
        ),
        ("dataset=nuscenes", "calibration compares a synthetic world with the thesis"),
    ],
)
def test_calibration_refuses_what_has_no_thesis_baselines(tmp_path, capsys, override, message):
    with pytest.raises(SystemExit) as e:
        calibration.main([override, "profile=smoke", f"paths.root_dir={tmp_path}"])
    assert e.value.code == 2 and message in capsys.readouterr().err


@pytest.mark.slow  # two worlds, two calibrations and two audits
def test_sensitivity_runs_each_variant_once_and_resumes(tmp_path, capsys):
    from bevlab.audit import sensitivity

    args = [
        "profile=smoke", f"paths.root_dir={tmp_path}", f"paths.cache_dir={smoke_cache()}",
        "calibration.name=case", "audit.samples=4", "audit.optimum_samples=2",
        "audit.optimum_steps=2", "audit.progress=false", "~calibration.variants.nuscenes",
        "+calibration.variants.nuscenes={scale2: ['++dataset.world.pseudolabels.confusion_scale=2']}",
    ]  # fmt: skip
    assert sensitivity.main(args) == 0
    path = tmp_path / "reports" / "calibration" / "case" / "sensitivity.json"
    res = json.loads(path.read_text())
    assert list(res["variants"]) == ["as configured", "scale2"]
    row = res["variants"]["scale2"]
    assert set(row) >= {
        "IPM",
        "Depth Unproj.",
        "optimum_objects",
        "agreement_objects",
        "optimum_samples_depth_unprojection_objects",
    }
    assert "| scale2 |" in capsys.readouterr().out
    res["variants"]["scale2"]["IPM"]["mean"] = -1.0  # a finished row is not run again
    path.write_text(json.dumps(res))
    assert sensitivity.main(args) == 0
    assert json.loads(path.read_text())["variants"]["scale2"]["IPM"]["mean"] == -1.0


@pytest.mark.slow  # two worlds and two calibrations
def test_geometry_pairs_the_two_sizes_on_the_same_sequences(tmp_path, capsys):
    from bevlab.audit import geometry

    args = [
        "profile=smoke", f"paths.root_dir={tmp_path}", f"paths.cache_dir={smoke_cache()}",
        "calibration.name=case", "calibration.geometry.towns=2",
        "calibration.geometry.thesis_size.nuscenes=['dataset.world.width=96','dataset.world.height=48']",
    ]  # fmt: skip
    assert geometry.main(args) == 0
    res = json.loads((tmp_path / "reports" / "calibration" / "case" / "geometry.json").read_text())
    assert res["sequences"] == 2 and "96 x 48 px" in res["thesis_size"]
    car = res["methods"]["IPM"]["Car"]
    assert car["difference"] == pytest.approx(car["thesis_size"] - car["cpu"])
    lo, hi = car["interval"]
    assert car["differs"] == (not lo <= 0 <= hi)
    assert "| difference |" in capsys.readouterr().out
