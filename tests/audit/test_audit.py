"""The supervision audit: its numbers on hand-computed cases (a box seen from known
poses through the depth renderer), and ``python -m bevlab.audit`` end to end on the three
synthetic schemes and the nuScenes and KITTI-360 fixtures."""

import json
import math

import pytest
import torch

from bevlab.audit.__main__ import main as audit_main
from bevlab.audit.agreement import (
    AgreementCounts,
    class_mask,
    positives,
    target_classes,
    truth_logits,
)
from bevlab.audit.coverage import labelled_pixels, observed_cells, true_cells, used_pixels
from bevlab.audit.landing import CATEGORIES, LandingCounts, footprint_rings, target_points
from bevlab.audit.optimum import fit_free_logits
from bevlab.geometry import BEVGrid
from bevlab.lit.supervision import RenderingSupervision
from bevlab.losses import BalancedBCE
from bevlab.losses.weighted import LossTerms
from bevlab.render import DepthRenderer
from tests.helpers import smoke_cache

# an 8 x 8 grid of 1 m cells, 0-8 m ahead, 4 m either side
GRID = BEVGrid(x=(0.0, 8.0), y=(4.0, -4.0), resolution=1.0)
BOX = (slice(4, 6), slice(3, 5))  # rows 4-5 (4-6 m ahead), columns 3-4: a 2 x 2 m box


def down_camera(forward: float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
    """K and T_bev_cam of an 8 x 8 camera 10 m above the grid looking straight down, image
    up = forward, one pixel a metre: pixel (u, v) at depth 10 sees cell (7 - v, u) at its
    centre (``forward`` metres further ahead: the cell ``forward`` rows further)."""
    K = torch.tensor([[10.0, 0, 3.5], [0, 10.0, 3.5], [0, 0, 1]])
    T = torch.eye(4)
    # camera x (right) = BEV -y, camera y (down the image) = BEV -x, camera z = BEV -z
    T[:3, :3] = torch.tensor([[0.0, -1, 0], [-1, 0, 0], [0, 0, -1]])
    T[:3, 3] = torch.tensor([4.0 + forward, 0.0, 10.0])
    return K, T


def box_batch(label_extra: int = 0, invalid: int = 0) -> dict:
    """One sample, two targets seen by ``down_camera``: the reference (T_ref_tgt = I) and
    a frame 2 m further ahead. Classes: 0 = road everywhere, 1 = the box. The PV labels are
    the truth seen by each pixel, plus ``label_extra`` box pixels beside the box (row 3 of
    the image = BEV row 4 ... ); ``invalid`` pixels of the box marked invalid in target 0."""
    K, T_bev_cam = down_camera()
    truth = torch.zeros(1, 2, 8, 8, dtype=torch.bool)
    truth[:, 0] = True
    truth[0, 1, BOX[0], BOX[1]] = True
    T_ref_tgt = torch.eye(4).repeat(1, 2, 1, 1)
    T_ref_tgt[0, 1, 1, 3] = -2.0  # camera y (down the image) -2 m = 2 m further ahead
    sem = torch.zeros(1, 2, 2, 8, 8, dtype=torch.bool)
    for s, shift in ((0, 0), (1, 2)):
        for v in range(8):
            for u in range(8):
                row = 7 - v + shift
                if row < 8:
                    sem[0, s, :, v, u] = truth[0, :, row, u]
                else:  # beyond the grid: road
                    sem[0, s, 0, v, u] = True
    extra = [(2, 2), (2, 5)][:label_extra]  # image (v, u) = BEV cells (5, 2), (5, 5)
    for v, u in extra:
        sem[0, 0, 1, v, u] = True
    valid = torch.ones(1, 2, 8, 8, dtype=torch.bool)
    for v, u in [(2, 3), (2, 4), (3, 3)][:invalid]:  # box cells (5, 3), (5, 4), (4, 3)
        valid[0, 0, v, u] = False
    return {
        "image": torch.zeros(1, 3, 8, 8),
        "K": K[None],
        "T_bev_cam": T_bev_cam[None],
        "tgt_depth": torch.full((1, 2, 8, 8), 10.0),
        "tgt_K": K.expand(1, 2, 3, 3).clone(),
        "T_ref_tgt": T_ref_tgt,
        "tgt_semantics": sem,
        "tgt_valid": valid,
        "tgt_is_ref": torch.tensor([[True, False]]),
        "bev_target": truth,
        "bev_valid": torch.ones(1, 8, 8, dtype=torch.bool),
        "meta": [{"seq_id": "box", "frame": 0}],
    }


def supervision(dynamic: torch.Tensor | None = None) -> RenderingSupervision:
    return RenderingSupervision(DepthRenderer(GRID), multilabel=True, dynamic_classes=dynamic)


def loss_terms() -> LossTerms:
    return LossTerms({"bce": BalancedBCE(2)}, {"bce": 1.0})


def test_down_camera_sees_each_cell_centre():
    b = box_batch()
    pts = target_points(b["tgt_depth"], b["tgt_K"], b["T_ref_tgt"], b["T_bev_cam"])
    # pixel (u=2, v=1): cell (6, 2), centre (6.5, 1.5); in the frame 2 m ahead: (8.5, 1.5)
    assert torch.allclose(pts[0, 0, 1, 2], torch.tensor([6.5, 1.5, 0.0]), atol=1e-5)
    assert torch.allclose(pts[0, 1, 1, 2], torch.tensor([8.5, 1.5, 0.0]), atol=1e-5)


def agreement_of(
    b: dict, t: RenderingSupervision
) -> tuple[AgreementCounts, torch.Tensor, torch.Tensor]:
    truth = truth_logits(b["bev_target"], True, 2)
    px, target, valid = t.supervised_pixels(b, truth)
    counts = AgreementCounts(2, ("all",))
    pred, v = positives(px.values, True, "logits"), class_mask(valid, 2)
    counts.update(pred, target_classes(target, True, 2), v, torch.zeros_like(px.index))
    return counts, used_pixels(target, valid, True, 2), observed_cells(t, b, tuple(truth.shape))


def test_agreement_of_the_true_box_counted_by_hand():
    counts, used, seen = agreement_of(box_batch(label_extra=2), supervision())
    # box pixels: 4 in target 0, rows 4-5 seen 2 rows lower in target 1 (v = 1, 2 -> rows
    # 8, 9: beyond the grid) ... target 1 sees cells 2..7 at v = 7..2: box rows 4, 5 at v = 5, 4
    assert counts.tp[0, 1] == 8 and counts.fp[0, 1] == 0 and counts.fn[0, 1] == 2
    s = counts.scores()
    assert s["precision"][1] == 1.0 and s["recall"][1] == pytest.approx(0.8)
    assert s["iou"][1] == pytest.approx(8 / 10) and s["iou"][0] == 1.0
    # target 1's two nearest rows (v = 0, 1) fall beyond the grid: 16 of 128 road pixels
    assert used[0] == 128 - 16
    labelled = labelled_pixels(box_batch(2)["tgt_semantics"], box_batch(2)["tgt_valid"], True, 2)
    assert labelled.tolist() == [128.0, 10.0]
    assert seen.all()  # every cell is some pixel's centre


def test_invalid_pixels_and_motion_masking_reduce_what_the_loss_observes():
    b = box_batch(invalid=3)
    counts, _, seen = agreement_of(b, supervision())
    assert counts.tp[0, 1] == 8 - 3
    truth = true_cells(b["bev_target"], b["bev_valid"], True, 2)
    assert (seen & truth)[0, 1].sum() == 4  # the 3 box cells are still seen by target 1
    # the box as a dynamic class: supervised on the reference frame only
    _, _, seen = agreement_of(b, supervision(dynamic=torch.tensor([False, True])))
    assert (seen & truth)[0, 1].sum() == 1 and seen[0, 0].all()


def test_footprint_rings():
    f = torch.zeros(1, 1, 8, 8, dtype=torch.bool)
    f[0, 0, 2:6, 2:6] = True  # a 4 x 4 footprint: 2 x 2 interior
    interior, outline = footprint_rings(f)
    assert interior.sum() == 4 and interior[0, 0, 3:5, 3:5].all()
    assert outline.sum() == 12 + 20  # its 12 boundary cells and the 20 around it


def test_landing_categories_counted_by_hand():
    f = torch.zeros(1, 2, 8, 8, dtype=torch.bool)
    f[0, 1, 2:6, 2:6] = True  # class 1's footprint: rows 2-5, columns 2-5

    def point(row: float, col: float) -> list[float]:
        return [row + 0.5, 3.5 - col, 0.0]  # the centre of cell (row, col)

    # (training point, training depth, true point, true depth) of 7 pixels of class 1
    cases = [
        (point(3, 3), 10, point(3, 3), 10),  # inside
        (point(2, 4), 10, point(2, 4), 10),  # outline (footprint edge)
        (point(1, 4), 10, point(1, 4), 10),  # outline (the cell before it)
        (point(0, 3), 8, point(2, 3), 10),  # front: a depth error, seen too near
        (point(7, 3), 12, point(5, 3), 10),  # behind
        (point(0, 7), 10, point(0, 7), 10),  # off ray: the truth misses too (moved)
        ([20.0, 0.0, 0.0], 30, point(3, 3), 10),  # outside the grid
    ]
    p_train = torch.tensor([c[0] for c in cases]).view(1, 1, 1, 7, 3)
    d_train = torch.tensor([float(c[1]) for c in cases]).view(1, 1, 1, 7)
    p_true = torch.tensor([c[2] for c in cases]).view(1, 1, 1, 7, 3)
    d_true = torch.tensor([float(c[3]) for c in cases]).view(1, 1, 1, 7)
    cls = torch.zeros(1, 1, 2, 1, 7, dtype=torch.bool)
    cls[:, :, 1] = True
    counts = LandingCounts([1], GRID)
    counts.update(
        cls, torch.ones(1, 1, 1, 7, dtype=torch.bool), f, p_train, d_train, p_true, d_true
    )
    assert dict(zip(CATEGORIES, counts.counts[0].tolist())) == {
        "inside": 1, "outline": 2, "front": 1, "behind": 1, "off_ray": 1, "outside_grid": 1,
    }  # fmt: skip
    assert counts.moved[0] == 1
    assert counts.shares()[1]["pixels"] == 7


def test_loss_optimum_recovers_the_box_from_exact_labels():
    b = box_batch()
    terms = loss_terms()
    terms["bce"].set_counts(torch.tensor([128.0, 8.0]), torch.tensor([128.0, 120.0]))
    (logits,) = fit_free_logits(supervision(), terms, [b], (2, 8, 8), steps=40, lr=0.5)
    assert torch.equal(logits[0] > 0, b["bev_target"][0])


@pytest.mark.parametrize(
    "dataset",
    [
        "synthetic_nuscenes",
        pytest.param("synthetic_kitti360", marks=pytest.mark.slow),
        pytest.param("synthetic_vssim", marks=pytest.mark.slow),
    ],
)
def test_audit_runs_on_each_synthetic_scheme(dataset, tmp_path, capsys):
    overrides = [
        f"dataset={dataset}", "profile=smoke", f"paths.root_dir={tmp_path}",
        f"paths.cache_dir={smoke_cache()}", "audit.samples=3", "audit.optimum_samples=2",
        "audit.optimum_steps=2", "audit.progress=false", "audit.name=case",
    ]  # fmt: skip
    assert audit_main(overrides) == 0
    res = json.loads((tmp_path / "reports" / "audit" / "case" / "audit.json").read_text())
    s = res["summary"]
    for key in ("layout_iou", "objects_iou", "optimum_miou", "optimum_objects_miou"):
        assert s[key] is None or 0.0 <= s[key] <= 1.0, (key, s[key])
    # the true road, rendered, agrees with the road's own labels (class 0 of every scheme)
    assert res["classes"][0] in ("drivable_area", "road")
    assert res["agreement"]["training"]["all"]["iou"][0] > 0.5
    assert res["samples"] == 3 and res["landing"] is not None
    assert "true BEV" in (tmp_path / "reports" / "audit" / "case" / "audit.md").read_text()
    assert "audit: 3 samples" in capsys.readouterr().out


@pytest.mark.parametrize(
    "override, message",
    [
        ("mode=supervised", "mode: the audit measures rendering supervision"),
        ("audit.samples=0", "audit.samples: expected an integer >= 1, got 0"),
        ("audit.optimum_steps=-1", "audit.optimum_steps: expected an integer >= 0, got -1"),
    ],
)
def test_audit_refuses_bad_settings_by_name(tmp_path, capsys, override, message):
    with pytest.raises(SystemExit) as e:
        audit_main([override, "profile=smoke", f"paths.root_dir={tmp_path}"])
    assert e.value.code == 2 and message in capsys.readouterr().err


def test_audit_runs_on_the_real_fixtures(tmp_path, capsys):
    from tests.fixtures.kitti360 import write_kitti360
    from tests.fixtures.nuscenes import write_nuscenes

    nusc, kitti = write_nuscenes(tmp_path / "nuscenes"), write_kitti360(tmp_path / "kitti360")
    R = 25 / 336
    for name, overrides in {
        "nusc": ["dataset=nuscenes", f"dataset.root={nusc}", "dataset.version=v1.0-mini",
                 "dataset.image_size=[64,32]"],
        "kitti": ["dataset=kitti360", f"dataset.root={kitti}", "dataset.image_size=[64,32]",
                  f"dataset.grid.resolution={8 * R}"],
    }.items():  # fmt: skip
        common = [
            "profile=smoke", f"paths.root_dir={tmp_path}", "audit.samples=2",
            "audit.optimum_samples=1", "audit.optimum_steps=2", "audit.progress=false",
            f"audit.name={name}",
        ]  # fmt: skip
        assert audit_main([*overrides, *common]) == 0
        res = json.loads((tmp_path / "reports" / "audit" / name / "audit.json").read_text())
        assert res["landing"] is None  # no true depth of target frames in real data
        assert 0.0 <= res["summary"]["optimum_miou"] <= 1.0
        # no PV ground truth: nuScenes has none, KITTI-360's covers its training drives only
        assert "layout_iou_pv_truth" not in res["summary"] and res["pv_truth_missing"]
        assert not any(isinstance(v, float) and math.isnan(v) for v in res["used_share"])
