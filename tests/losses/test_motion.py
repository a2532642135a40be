"""Motion masking: dynamic classes supervised on the reference frame only."""

import pytest
import torch

from bevlab.losses import BalancedBCE, Dice
from bevlab.losses.motion import dynamic_class_mask, mask_dynamic

NAMES = ["road", "car", "sidewalk", "person"]
DYN = dynamic_class_mask(NAMES, ["car", "person", "bus"])


def test_dynamic_class_mask_keeps_the_datasets_classes_and_names_the_key():
    assert DYN.tolist() == [False, True, False, True]
    with pytest.raises(ValueError, match=r"motion.dynamic_classes: none of \['bus'\]"):
        dynamic_class_mask(NAMES, ["bus"])


def test_multilabel_dynamic_channels_only_on_the_reference_frame():
    target = torch.zeros(2, 4, 3, 5, dtype=torch.bool)
    valid = torch.ones(2, 3, 5, dtype=torch.bool)
    valid[:, 0, 0] = False
    is_ref = torch.tensor([True, False])[:, None, None]
    v = mask_dynamic(target, valid, is_ref, DYN, multilabel=True)
    assert v.shape == (2, 4, 3, 5)
    assert torch.equal(v[0], valid[0].expand(4, 3, 5))  # reference: every class
    assert v[1, [0, 2]].equal(valid[1].expand(2, 3, 5))  # other frame: static classes
    assert not v[1, [1, 3]].any()  # ... and no dynamic class


def test_multiclass_pixels_of_dynamic_classes_only_on_the_reference_frame():
    target = torch.tensor([[[0, 1, 2, 3, 255]], [[0, 1, 2, 3, 255]]])
    valid = target != 255
    v = mask_dynamic(
        target, valid, torch.tensor([True, False])[:, None, None], DYN, multilabel=False
    )
    assert v.tolist() == [[[True, True, True, True, False]], [[True, False, True, False, False]]]


@pytest.mark.parametrize("term", [BalancedBCE(4), Dice(4, multilabel=True)])
def test_multilabel_terms_take_a_mask_per_class(term):
    g = torch.Generator().manual_seed(0)
    logits = torch.randn(2, 4, 3, 5, generator=g)
    target = torch.rand(2, 4, 3, 5, generator=g) > 0.5
    valid = torch.rand(2, 3, 5, generator=g) > 0.3
    # a per-class mask equal on every class is the shared mask
    per_class = valid.unsqueeze(1).expand(2, 4, 3, 5)
    assert term(logits, target, per_class) == pytest.approx(term(logits, target, valid).item())
    # a masked-out channel does not change the loss, whatever it predicts
    m = mask_dynamic(target, valid, torch.zeros(2, 1, 1, dtype=torch.bool), DYN, multilabel=True)
    other = logits.clone()
    other[:, [1, 3]] = 50.0
    assert term(other, target, m) == pytest.approx(term(logits, target, m).item())
    assert term(other, target, valid) != pytest.approx(term(logits, target, valid).item())


def _renderer_inputs(B=1, S=2, H=6, W=8):
    from bevlab.geometry import CameraMount, intrinsics_from_hfov

    K = intrinsics_from_hfov(70.0, W, H).expand(B, S, 3, 3)
    T_bev_cam = CameraMount(height=1.5).T_bev_cam().expand(B, 4, 4)
    return torch.rand(B, S, H, W) * 10 + 3, K, torch.eye(4).expand(B, S, 4, 4), T_bev_cam


def test_zero_flow_renders_as_without_flow():
    from bevlab.geometry import BEVGrid
    from bevlab.render import DepthRenderer

    grid = BEVGrid(x=(1.0, 17.0), y=(8.0, -8.0), resolution=0.5)
    r = DepthRenderer(grid)
    bev = torch.randn(1, 3, *grid.shape)
    args = _renderer_inputs()
    a, va = r(bev, *args)
    b, vb = r(bev, *args, flow=torch.zeros(1, 2, *grid.shape), tgt_dt=torch.tensor([[0.0, 0.5]]))
    assert torch.equal(a, b) and torch.equal(va, vb)


def test_constant_flow_moves_samples_back_by_flow_times_dt():
    from bevlab.geometry import BEVGrid
    from bevlab.render import DepthRenderer

    grid = BEVGrid(x=(1.0, 17.0), y=(8.0, -8.0), resolution=0.5)
    r = DepthRenderer(grid)
    pts = torch.tensor([[[[5.0, 1.0, 0.2]], [[6.0, -2.0, 0.0]]]])  # (B=1, S=2, N=1, 3)
    flow = torch.zeros(1, 2, *grid.shape)
    flow[:, 0], flow[:, 1] = 4.0, -2.0  # 4 m/s forward, 2 m/s to the right
    q = r._displace(pts, flow, torch.tensor([[0.5, -1.0]]))
    assert torch.allclose(q[0, 0, 0], torch.tensor([3.0, 2.0, 0.2]))  # p - v * 0.5
    assert torch.allclose(q[0, 1, 0], torch.tensor([10.0, -4.0, 0.0]))  # p - v * (-1)


def test_flow_smoothness_is_zero_for_a_constant_flow():
    from bevlab.losses.motion import flow_smoothness

    assert flow_smoothness(torch.full((1, 2, 4, 5), 3.0)) == 0
    f = torch.zeros(1, 2, 4, 5)
    f[:, 0, :, 2:] = 1.0  # a step of 1 m/s between columns 1 and 2
    # 4 of the 2 x 4 x 4 differences between neighbouring columns are 1, none between rows
    assert flow_smoothness(f).item() == pytest.approx(4 / 32)


def test_dynamic_probability_gates_the_flow_where_a_moving_class_is_predicted():
    from bevlab.losses.motion import dynamic_probability

    bev = torch.tensor([[2.0, -1.0], [-3.0, 0.5], [0.0, 4.0]]).view(1, 3, 1, 2)  # (1, C, 1, 2)
    dynamic = torch.tensor([False, True, True])
    multi = dynamic_probability(bev, dynamic, multilabel=True)
    assert multi.shape == (1, 1, 1, 2)
    assert torch.allclose(multi.flatten(), torch.tensor([0.0, 4.0]).sigmoid())  # the largest
    single = dynamic_probability(bev, dynamic, multilabel=False)
    assert torch.allclose(single.flatten(), 1 - bev.softmax(1)[0, 0].flatten())  # the mass


def test_masking_what_moved_keeps_dynamic_classes_where_the_object_stood_still():
    from bevlab.geometry import BEVGrid, CameraMount, intrinsics_from_hfov
    from bevlab.lit.supervision import RenderingSupervision
    from bevlab.render import DepthRenderer

    grid = BEVGrid(x=(1.0, 17.0), y=(8.0, -8.0), resolution=0.5)
    B, S, H, W = 1, 3, 6, 8  # targets t, t + 0.5 s, t + 1 s
    batch = {
        "tgt_depth": torch.full((B, S, H, W), 6.0),
        "tgt_K": intrinsics_from_hfov(60.0, W, H).expand(B, S, 3, 3),
        "T_ref_tgt": torch.eye(4).expand(B, S, 4, 4),
        "T_bev_cam": CameraMount(height=1.5).T_bev_cam()[None],
        "tgt_semantics": torch.ones(B, S, 2, H, W, dtype=torch.bool),  # a car on the road
        "tgt_valid": torch.ones(B, S, H, W, dtype=torch.bool),
        "tgt_is_ref": torch.tensor([[True, False, False]]),
        "tgt_dt": torch.tensor([[0.0, 0.5, 1.0]]),
        "tgt_speed": torch.zeros(B, S, H, W),
    }
    batch["tgt_speed"][..., : W // 2] = 0.4  # the left half sees an object at 0.4 m/s
    dynamic = torch.tensor([False, True])  # (road, car)

    def valid(moved_m):
        supervision = RenderingSupervision(
            DepthRenderer(grid), multilabel=True, dynamic_classes=dynamic, moved_m=moved_m
        )
        px, _, v = supervision.supervised_pixels(batch, torch.zeros(B, 2, *grid.shape))
        return px, v[0]

    px, everything = valid(None)
    _, moved = valid(0.25)
    frame, left = px.frame, px.index % W < W // 2
    assert everything[0].all() and moved[0].all()  # the road: every frame
    assert torch.equal(everything[1], frame == 0)  # the car: the reference frame only
    # moved 0.2 m by t + 0.5 s (kept), 0.4 m by t + 1 s (left out); the right half: still
    assert torch.equal(moved[1], (frame < 2) | ~left)
