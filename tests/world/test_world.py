import hashlib
import json
import math
from pathlib import Path

import pytest
import torch

from bevlab.geometry import CameraMount, CameraRig, pixel_grid, points_to_bev, unproject_depth
from bevlab.world.config import WorldConfig
from bevlab.world.errors import DepthErrorConfig, PseudoLabelConfig, predicted_depth, pseudolabels
from bevlab.world.frame import render_view
from bevlab.world.generate import generate
from bevlab.world.materials import GROUND, M
from bevlab.world.rigs import get_rig
from bevlab.world.schemes import IGNORE, SCHEMES
from bevlab.world.sequence import render_sequence
from bevlab.world.spec import DatasetSpec
from bevlab.world.town import Town


@pytest.fixture(scope="module")
def town():
    return Town.generate(11)


def _oracle_agreement(spec: DatasetSpec, town: Town, rig: CameraRig, debug=None) -> float:
    scheme = spec.label_scheme()
    grid = spec.bev_grid()
    ground_pv = [scheme.material_pv_lut()[M[g]].item() for g in GROUND]
    agree = total = 0
    for q in range(2):
        seq = render_sequence(spec, town, q, "oracle", rig=rig)
        for f in seq.frames:
            d = f.depth.flatten()
            pts = unproject_depth(pixel_grid(rig.height, rig.width).reshape(-1, 2), d, rig.K())
            bev = points_to_bev(pts, rig.T_bev_cam())[:, :2]
            rc, inside = grid.metric_to_cell(bev)
            pv = f.semantics.flatten().long()
            sel = (
                inside
                & (d > 0)
                & torch.isin(pv, torch.tensor(ground_pv))
                & (f.instance.flatten() == 0)
            )
            r, c = rc[sel, 0], rc[sel, 1]
            if scheme.multilabel:
                want = scheme.pv_to_bev_lut()[pv[sel]][:, :4].bool()
                got = f.bev[:4, r, c].T
                ok = (want == got).all(1)
            else:
                want = scheme.pv_to_bev_ids()[pv[sel]]
                got = f.bev[r, c].long()
                # compare where the BEV shows the ground (a top-down BEV also shows canopies)
                ground_bev = scheme.material_bev_lut()[[M[g] for g in GROUND]].any(0)
                keep = (got != IGNORE) & ground_bev[got.clamp(max=scheme.num_classes - 1)]
                ok, want, got = (want == got)[keep], want[keep], got[keep]
                if debug is not None:
                    debug.append(torch.stack([want[~ok], got[~ok]], 1))
            agree += int(ok.sum())
            total += int(ok.numel())
    assert total > 2000
    return agree / total


@pytest.mark.parametrize("scheme", sorted(SCHEMES))
@pytest.mark.parametrize(
    "mount", [CameraMount(height=1.5, pitch=-7.0), CameraMount(height=1.5, roll=5.0)]
)
def test_oracle_consistency(town, scheme, mount):
    # 0.25 m cells (the fine end of the nuScenes-like range): a cell's class is that of its
    # centre, so pixels in cells cut by a class boundary disagree by construction
    spec = DatasetSpec.from_dict(
        {"scheme": scheme, "width": 96, "height": 54, "frames": 3, "resolution": 0.25}
    )
    frac = _oracle_agreement(spec, town, CameraRig("test", 96, 54, 70.0, mount))
    assert frac >= 0.95, (
        f"{scheme}: only {frac:.3f} of ground pixels agree with the BEV ground truth"
    )


def _flat_empty_town() -> Town:
    cfg = WorldConfig()
    cfg.ground.slope = cfg.ground.undulation = cfg.ground.camber = cfg.ground.kerb = 0.0
    t = Town.generate(5, cfg)
    t.boxes, t.box_material, t.box_instance = t.boxes[:0], t.box_material[:0], t.box_instance[:0]
    t.spheres, t.sphere_material, t.sphere_instance = (
        t.spheres[:0],
        t.sphere_material[:0],
        t.sphere_instance[:0],
    )
    t.agents = t.agents.subset(torch.zeros(len(t.agents), dtype=torch.bool))
    return t


@pytest.mark.parametrize("pitch", [-10.0, -5.0, 5.0, 10.0])
def test_horizon_moves_with_pitch(pitch):
    t = _flat_empty_town()

    def horizon_row(p):
        rig = CameraRig("h", 64, 200, 40.0, CameraMount(height=1.5, pitch=p))
        T = torch.eye(4)
        T[:3, :3] = rig.T_bev_cam()[:3, :3]
        T[:3, 3] = torch.tensor([0.0, 0.0, 1.5])
        v = render_view(t, rig, T, 0.0, 0)
        col = v.material[:, 32]
        sky_rows = torch.nonzero(col == M["sky"]).flatten()
        return sky_rows.max().item() + 0.5  # boundary between the last sky row and the ground

    rig = CameraRig("h", 64, 200, 40.0)
    f = rig.K()[0, 0].item()
    shift = horizon_row(pitch) - horizon_row(0.0)
    assert abs(shift - f * math.tan(math.radians(pitch))) <= 1.0


def test_ground_is_not_a_plane(town):
    xy = torch.rand(2000, 2) * 200 - 100
    z = town.ground_height(xy)
    assert z.std() > 0.05
    kerb = town.material_at(xy) == M["sidewalk"]
    road = town.material_at(xy) == M["road"]
    local = town.height.flatten()[town._index(xy)]
    assert local[kerb].mean() - local[road].mean() > 0.1


def _digest(root: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def test_generation_is_deterministic_and_resumable(tmp_path):
    spec = DatasetSpec.from_dict(
        {
            "width": 48,
            "height": 24,
            "frames": 2,
            "splits": {"train": {"towns": 1, "sequences_per_town": 2}},
        }
    )
    a = generate(spec, tmp_path / "a", workers=1, progress=False)
    b = generate(spec, tmp_path / "b", workers=2, progress=False)
    assert _digest(a) == _digest(b)
    # an incomplete sequence (no meta.json) is regenerated, finished ones are kept
    meta = a / "train" / "train_000_01" / "meta.json"
    meta.unlink()
    kept = (a / "train" / "train_000_00" / "meta.json").stat().st_mtime_ns
    generate(spec, a, workers=1, progress=False)
    assert (
        meta.is_file() and (a / "train" / "train_000_00" / "meta.json").stat().st_mtime_ns == kept
    )
    assert _digest(a) == _digest(b)


def test_splits_use_disjoint_towns():
    spec = DatasetSpec()
    seeds = {s: {spec.town_seed(s, t) for t in range(spec.splits[s].towns)} for s in spec.splits}
    assert not (seeds["train"] & seeds["val"]) and not (seeds["train"] & seeds["test"])
    assert not (seeds["val"] & seeds["test"])


def test_moving_objects_move_and_static_freezes(town):
    b0, _, i0 = town.solids_at(0.0)
    b1, _, i1 = town.solids_at(1.0)
    moved = (b0[:, :2] - b1[:, :2]).norm(dim=1)
    assert (moved > 0.5).sum() > 10 and torch.equal(i0, i1)
    static_cfg = WorldConfig()
    static_cfg.objects.moving = False
    st = Town.generate(11, static_cfg)
    assert torch.equal(st.solids_at(0.0)[0], st.solids_at(3.0)[0])


def test_depth_error_statistics():
    g = torch.Generator().manual_seed(0)
    depth = torch.full((120, 200), 20.0)
    cfg = DepthErrorConfig(scale_sigma=0.0, rel_sigma=0.02, quad_sigma=0.0, bleed_px=0)
    d = predicted_depth(depth, cfg, g)
    assert abs((d - 20).std().item() - 0.4) < 0.06 and abs((d - 20).mean().item()) < 0.1
    logs = [
        predicted_depth(
            depth, DepthErrorConfig(scale_sigma=0.05, rel_sigma=0.0, quad_sigma=0.0, bleed_px=0), g
        )
        .mean()
        .div(20)
        .log()
        .item()
        for _ in range(300)
    ]
    assert abs(torch.tensor(logs).std().item() - 0.05) < 0.01
    # bleeding creates intermediate depths only next to discontinuities
    step = torch.full((40, 40), 10.0)
    step[:, 20:] = 30.0
    b = predicted_depth(step, DepthErrorConfig(0.0, 0.0, 0.0, bleed_px=2), g)
    mid = (b > 10.5) & (b < 29.5)
    assert mid[:, 18:22].any() and not mid[:, :17].any() and not mid[:, 23:].any()


def test_pseudolabel_error_statistics(town):
    spec = DatasetSpec.from_dict({"width": 128, "height": 72, "frames": 3})
    seq = render_sequence(spec, town, 0, "p")
    scheme = spec.label_scheme()
    acc = []
    for f in seq.frames:
        off = PseudoLabelConfig(
            boundary_px=0.0, confusion_scale=0.0, miss_prob=0.0, never_found=False
        )
        g = torch.Generator().manual_seed(1)
        ground = scheme.material_pv_lut()[torch.zeros_like(f.instance)]
        assert torch.equal(
            pseudolabels(f.semantics, f.instance, f.depth, ground, scheme, off, g), f.semantics
        )
        acc.append((f.pseudo == f.semantics).float().mean().item())
        assert not (f.pseudo == scheme.pv_classes.index("carpark")).any()
    assert 0.75 < sum(acc) / len(acc) < 0.995
    # every far object instance is missed with miss_prob = 1
    f = seq.frames[0]
    g = torch.Generator().manual_seed(2)
    cfg = PseudoLabelConfig(
        boundary_px=0.0, confusion_scale=0.0, miss_prob=1.0, max_depth=15.0, min_pixels=0
    )
    ground = torch.full_like(f.semantics, scheme.pv_classes.index("drivable_area"))
    p = pseudolabels(f.semantics, f.instance, f.depth, ground, scheme, cfg, g)
    obj_ids = torch.tensor([scheme.pv_classes.index(c) for c in scheme.object_classes])
    far = torch.isin(f.semantics.long(), obj_ids)
    inst_near = f.instance[far & (f.depth <= 15.0)].unique()
    far &= ~torch.isin(f.instance, inst_near)
    assert far.any() and not torch.isin(p[far].long(), obj_ids).any()


def test_rig_presets_cover_vssim_viewpoints():
    from bevlab.world.rigs import VSSIM_VIEWPOINTS

    assert len(VSSIM_VIEWPOINTS) == 8
    assert get_rig("vssim_pitch_p10").mount.pitch == 10.0
    assert abs(get_rig("kitti360_front", 1408, 376).K()[0, 0].item() - 552.55) < 1.0


@pytest.mark.slow
@pytest.mark.parametrize("scheme", sorted(SCHEMES))
def test_every_class_appears_in_default_dataset(scheme):
    spec = DatasetSpec.from_dict({"scheme": scheme})
    sch = spec.label_scheme()
    seen_bev = torch.zeros(sch.num_classes, dtype=torch.bool)
    seen_pv = torch.zeros(256, dtype=torch.bool)
    for t, q, sid in spec.sequence_ids("train"):
        if seen_bev.all() and seen_pv[list(range(len(sch.pv_classes)))].all():
            break
        town = Town.generate(spec.town_seed("train", t), spec.world)
        for f in render_sequence(spec, town, q, sid).frames:
            if sch.multilabel:
                seen_bev |= (f.bev & f.bev_valid).flatten(1).any(1)
            else:
                ids = f.bev[f.bev_valid].long().unique()
                seen_bev[ids] = True
            seen_pv[f.semantics.long().unique()] = True
    missing = [c for c, s in zip(sch.bev_classes, seen_bev.tolist()) if not s]
    assert not missing, f"{scheme}: BEV classes never seen: {missing}"


def test_occlusion_rules_behind_a_car():
    from bevlab.geometry import BEVGrid
    from bevlab.world.frame import bev_truth
    from bevlab.world.schemes import KITTI360, NUSCENES

    t = _flat_empty_town()
    rig = CameraRig("o", 96, 54, 70.0, CameraMount(height=1.5))
    T = torch.eye(4)
    T[:3, :3] = rig.T_bev_cam()[:3, :3]
    T[:3, 3] = torch.tensor([0.0, float(t.roads[0].points[40, 1]), 1.5])
    T[0, 3] = float(t.roads[0].points[40, 0])
    # a car 10 m ahead on the optical axis (7.75-12.25 m), and a building far behind it
    fwd = T[:3, 2]
    yaw = math.atan2(fwd[1], fwd[0])

    def box_ahead(dist, z0, length, width, height):
        return torch.tensor(
            [[T[0, 3] + dist * fwd[0], T[1, 3] + dist * fwd[1], z0, yaw, length, width, height]]
        )

    car = box_ahead(10.0, -0.2, 4.5, 1.9, 1.7)
    far = box_ahead(45.0, -0.5, 4.0, 30.0, 12.0)
    t.boxes = torch.cat([car, far])
    t.box_material = torch.tensor([M["car"], M["building"]])
    t.box_instance = torch.tensor([1, 2])
    grid = BEVGrid(x=(1.0, 33.0), y=(16.0, -16.0), resolution=0.5)
    view = render_view(t, rig, T, 0.0, 0)
    _, strict = bev_truth(t, KITTI360, grid, rig, T, 0.0, view.depth)
    _, pon = bev_truth(t, NUSCENES, grid, rig, T, 0.0, view.depth)
    rc, _ = grid.metric_to_cell(torch.tensor([[15.0, 0.0]]))  # 15 m ahead: behind the car
    r, c = rc[0].tolist()
    assert not strict[r, c] and pon[r, c]
    rc, _ = grid.metric_to_cell(torch.tensor([[10.0, 0.0]]))  # the car's own cell is valid in both
    assert strict[rc[0, 0], rc[0, 1]] and pon[rc[0, 0], rc[0, 1]]


def test_a_rig_mix_gives_each_sequence_one_of_its_rigs(tmp_path):
    mix = ["vssim_default", "vssim_bottom", "vssim_top_left", "vssim_roll_p5"]
    spec = DatasetSpec.from_dict(
        {
            "scheme": "vssim",
            "rig": mix,
            "width": 48,
            "height": 24,
            "frames": 1,
            "splits": {"train": {"towns": 2, "sequences_per_town": 2}},
        }
    )
    root = generate(spec, tmp_path / "mix", workers=1, progress=False)
    rigs = sorted(
        json.loads(m.read_text())["rig"]["name"] for m in (root / "train").glob("*/meta.json")
    )
    assert rigs == sorted(mix), "four sequences, each rig of the mix once"
    with pytest.raises(ValueError, match="distinct presets"):
        DatasetSpec.from_dict({"rig": ["vssim_default", "vssim_default"]})
    with pytest.raises(ValueError, match="unknown rig 'vssim_upside_down'"):
        DatasetSpec.from_dict({"rig": ["vssim_default", "vssim_upside_down"]})


def test_occupancy_fills_objects_and_the_ground_and_leaves_the_road_free(town):
    spec = DatasetSpec.from_dict({"occupancy": True, "frames": 3})
    assert spec.hash() != DatasetSpec().hash()
    assert DatasetSpec.from_dict({"occupancy": False}).hash() == DatasetSpec().hash()
    seq = render_sequence(spec, town, 0, "occ")
    names = spec.label_scheme().bev_classes
    cars = road = ground = 0.0
    n_car = n_road = 0
    for f in seq.frames:
        occ = f.occupancy  # (Z, Hb, Wb): bins of 0.5 m from z = -1
        assert occ.shape == (8, *spec.bev_grid().shape)
        vehicle = f.bev[names.index("car")] | f.bev[names.index("truck")]
        free_road = f.bev[names.index("drivable_area")] & ~f.bev[list(range(4, len(names)))].any(0)
        cars += occ[3][vehicle].float().sum()  # 0.5-1.0 m above the ground
        n_car += int(vehicle.sum())
        road += occ[3][free_road].float().sum()
        n_road += int(free_road.sum())
        ground += occ[0].float().mean()  # 0.5-1.0 m below it
    assert n_car > 10 and cars / n_car > 0.9
    assert road / n_road < 0.05
    assert ground / len(seq.frames) > 0.95


def test_errors_specified_at_a_reference_width_scale_with_the_image(town):
    """World v2: pixel quantities of the error models are pixels of the reference width; at
    scale 1 the models are world v1's, bit for bit, and a smaller scale wobbles less."""
    spec = DatasetSpec.from_dict({"width": 128, "height": 72, "frames": 1})
    f = render_sequence(spec, town, 0, "p").frames[0]
    scheme = spec.label_scheme()
    ground = scheme.material_pv_lut()[torch.zeros_like(f.instance)]
    wobble = PseudoLabelConfig(boundary_px=3.0, confusion_scale=0.0, miss_prob=0.0)

    def labels(scale=None):
        g = torch.Generator().manual_seed(3)
        args = (f.semantics, f.instance, f.depth, ground, scheme, wobble, g)
        return pseudolabels(*args) if scale is None else pseudolabels(*args, scale=scale)

    assert torch.equal(labels(), labels(1.0))
    changed = [(labels(s) != f.semantics).float().mean().item() for s in (1.0, 0.2)]
    assert changed[1] < 0.5 * changed[0]
    step = torch.full((40, 40), 10.0)
    step[:, 20:] = 30.0
    cfg = DepthErrorConfig(0.0, 0.0, 0.0, bleed_px=1)
    bled = [
        ((predicted_depth(step, cfg, torch.Generator().manual_seed(0), s) - step).abs() > 0.5)
        .float()
        .sum()
        .item()
        for s in (1.0, 0.2)
    ]
    assert bled[0] > 0 and bled[1] < 0.5 * bled[0]  # a fifth of a pixel: fewer pixels bleed
    v2 = DatasetSpec.from_dict({"width": 192, "error_reference_width": 896})
    assert v2.error_scale() == pytest.approx(192 / 896) and v2.hash() != DatasetSpec().hash()
    with pytest.raises(ValueError, match="error_reference_width: expected a width in pixels"):
        DatasetSpec.from_dict({"error_reference_width": 0})


def test_config_confusions_relabel_a_class_and_leave_v1_hashes_alone(town):
    spec = DatasetSpec.from_dict({"width": 128, "height": 72, "frames": 1})
    f = render_sequence(spec, town, 0, "p").frames[0]
    scheme = spec.label_scheme()
    ground = scheme.material_pv_lut()[torch.zeros_like(f.instance)]
    walk, road = scheme.pv_classes.index("walkway"), scheme.pv_classes.index("drivable_area")
    assert (f.semantics == walk).any()
    cfg = PseudoLabelConfig(
        boundary_px=0.0, miss_prob=0.0, confusions=(("walkway", "drivable_area", 1.0),)
    )
    p = pseudolabels(f.semantics, f.instance, f.depth, ground, scheme, cfg, torch.Generator())
    assert not (p == walk).any() and (p[f.semantics == walk] == road).all()
    with_default = DatasetSpec.from_dict({"pseudolabels": {"confusions": []}})
    assert with_default.hash() == DatasetSpec().hash()  # a v1 cache keeps its key


def test_speed_product_is_the_speed_of_the_moving_object_each_pixel_sees(town, tmp_path):
    from bevlab.data.frames import TargetConfig
    from bevlab.data.synthetic import SyntheticSequences
    from bevlab.world.sequence import instance_speeds

    assert DatasetSpec.from_dict({"speed": False}).hash() == DatasetSpec().hash()
    speeds = instance_speeds(town)
    moving = town.agents.instance[town.agents.speed != 0]
    assert (speeds[moving] > 0).all() and speeds[0] == 0 and speeds[town.box_instance].eq(0).all()
    still = Town.generate(11, WorldConfig.from_dict({"objects": {"moving": False}}))
    assert instance_speeds(still).eq(0).all()
    spec = DatasetSpec.from_dict(
        {"width": 96, "height": 48, "frames": 3, "speed": True,
         "splits": {"train": {"towns": 1, "sequences_per_town": 1}}}
    )  # fmt: skip
    assert spec.hash() != DatasetSpec.from_dict({**spec.to_dict(), "speed": False}).hash()
    sample_town = Town.generate(spec.town_seed("train", 0), spec.world)
    seq = render_sequence(spec, sample_town, 0, "x")
    in_view = sample_town.agents.instance[sample_town.agents.speed != 0]
    for f in seq.frames:
        assert torch.equal(f.speed == 0, ~torch.isin(f.instance, in_view))
    assert sum(int((f.speed > 0).sum()) for f in seq.frames) > 20  # moving objects in view
    # written in 0.1 m/s steps, read as the targets' tgt_speed (S, H, W)
    root = generate(spec, tmp_path / "w", workers=1, progress=False)
    ds = SyntheticSequences(root, "train", TargetConfig(offsets=(0, 1)), load_speed=True)
    got = ds[0]["tgt_speed"]
    assert got.shape == (2, 48, 96)
    assert (got - torch.stack([seq.frames[k].speed for k in (0, 1)])).abs().max() <= 0.05 + 1e-6
    (root / "train" / "train_000_00" / "meta.json").write_text(
        json.dumps({**json.loads((root / "train" / "train_000_00" / "meta.json").read_text()),
                    "speed_scale": None})
    )  # fmt: skip
    with pytest.raises(ValueError, match=r"\+dataset.world.speed=true"):
        SyntheticSequences(root, "train", TargetConfig(offsets=(0, 1)), load_speed=True)[0]
