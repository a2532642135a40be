import math

import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from kornia.geometry.camera import PinholeCamera

from bevlab.geometry import (
    crop_intrinsics,
    intrinsics_from_hfov,
    pixel_grid,
    project,
    scale_intrinsics,
    unproject_depth,
    unproject_range,
)

cams = st.tuples(
    st.floats(30, 130), st.integers(16, 400), st.integers(16, 300), st.integers(0, 2**31 - 1)
)


@settings(max_examples=40, deadline=None)
@given(cams)
def test_project_unproject_roundtrip(cam):
    hfov, W, H, seed = cam
    g = torch.Generator().manual_seed(seed)
    K = intrinsics_from_hfov(hfov, W, H, dtype=torch.float64)
    px = torch.rand(50, 2, generator=g, dtype=torch.float64) * torch.tensor([W, H]) - 0.5
    d = torch.rand(50, generator=g, dtype=torch.float64) * 80 + 0.5
    x = unproject_depth(px, d, K)
    assert torch.allclose(x[:, 2], d)
    px2, d2 = project(x, K)
    assert torch.allclose(px2, px, atol=1e-8) and torch.allclose(d2, d)
    pts = torch.randn(50, 3, generator=g, dtype=torch.float64) * 5
    pts[:, 2] = torch.rand(50, generator=g, dtype=torch.float64) * 39 + 1  # in front: 1-40 m
    px3, z = project(pts, K)
    assert torch.allclose(unproject_depth(px3, z, K), pts, atol=1e-8)
    rng = pts.norm(dim=-1)
    assert torch.allclose(unproject_range(px3, rng, K), pts, atol=1e-8)


def test_hfov_definition():
    K = intrinsics_from_hfov(90.0, 200, 100)
    assert math.isclose(K[0, 0].item(), 100.0, rel_tol=1e-6)
    # the left edge of pixel 0 lies at -45 degrees
    assert math.isclose((K[0, 2].item() + 0.5) / K[0, 0].item(), 1.0, rel_tol=1e-6)


def test_scale_intrinsics_keeps_edges():
    K = intrinsics_from_hfov(70.0, 640, 320, dtype=torch.float64)
    K2 = scale_intrinsics(K, 0.5, 0.25)
    # image edges (-0.5 and W-0.5) map to the new edges: same ray through the same edge
    edge = torch.tensor([[-0.5, -0.5], [639.5, 319.5]], dtype=torch.float64)
    edge2 = torch.tensor([[-0.5, -0.5], [319.5, 79.5]], dtype=torch.float64)
    r1 = unproject_depth(edge, torch.ones(2, dtype=torch.float64), K)
    r2 = unproject_depth(edge2, torch.ones(2, dtype=torch.float64), K2)
    assert torch.allclose(r1, r2)


def test_crop_intrinsics():
    K = intrinsics_from_hfov(70.0, 640, 320, dtype=torch.float64)
    Kc = crop_intrinsics(K, 100, 20)
    x = torch.tensor([[1.0, 2.0, 10.0]], dtype=torch.float64)
    assert torch.allclose(project(x, K)[0] - torch.tensor([100.0, 20.0]), project(x, Kc)[0])


def test_pixel_grid_layout():
    g = pixel_grid(3, 4)
    assert g.shape == (3, 4, 2) and g[2, 1].tolist() == [1.0, 2.0]


def test_agrees_with_kornia_pinhole():
    K = intrinsics_from_hfov(80.0, 120, 60, dtype=torch.float64)
    K4 = torch.eye(4, dtype=torch.float64)[None]
    K4[0, :3, :3] = K
    cam = PinholeCamera(
        K4,
        torch.eye(4, dtype=torch.float64)[None],
        torch.tensor([60.0], dtype=torch.float64),
        torch.tensor([120.0], dtype=torch.float64),
    )
    pts = torch.tensor([[[1.0, -0.5, 7.0], [-3.0, 1.0, 20.0]]], dtype=torch.float64)
    assert torch.allclose(cam.project(pts), project(pts, K)[0])


def test_unproject_gradcheck():
    K = intrinsics_from_hfov(70.0, 64, 32, dtype=torch.float64)
    px = torch.rand(5, 2, dtype=torch.float64, requires_grad=True)
    d = (torch.rand(5, dtype=torch.float64) + 1).requires_grad_()
    assert torch.autograd.gradcheck(lambda p, z: unproject_depth(p, z, K), (px, d))
    pts = (torch.rand(5, 3, dtype=torch.float64) + torch.tensor([0, 0, 2.0])).requires_grad_()
    assert torch.autograd.gradcheck(lambda x: project(x, K)[0], (pts,))
