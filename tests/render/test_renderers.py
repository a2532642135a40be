import pytest
import torch

from bevlab.geometry import BEVGrid, CameraMount, intrinsics_from_hfov
from bevlab.render import DepthRenderer, StepDensity, VolumetricRenderer, WorldOccupancy

GRID = BEVGrid(x=(1.0, 33.0), y=(16.0, -16.0), resolution=0.5)


def _scene(B=2, S=2, H=12, W=16):
    K = intrinsics_from_hfov(70.0, W, H).expand(B, S, 3, 3)
    T_bev_cam = CameraMount(height=1.5, pitch=-3.0).T_bev_cam().expand(B, 4, 4)
    T_ref_tgt = torch.eye(4).expand(B, S, 4, 4).clone()
    T_ref_tgt[:, 1, 2, 3] = 2.0  # the second target is 2 m ahead of the reference
    depth = torch.rand(B, S, H, W) * 15 + 3
    return K, T_bev_cam, T_ref_tgt, depth


def _analytic_bev(B=2):
    """class 0 left of y = 0, class 1 right of it (logits +-5)."""
    cells = GRID.cell_centres()
    left = (cells[..., 1] > 0).float()
    return torch.stack([left, 1 - left])[None].expand(B, 2, *GRID.shape) * 10 - 5


def test_analytic_bev_renders_expected_pv():
    K, T_bev_cam, T_ref_tgt, depth = _scene()
    out, valid = DepthRenderer(GRID)(_analytic_bev(), depth, K, T_ref_tgt, T_bev_cam)
    assert out.shape == (2, 2, 2, 12, 16) and valid.shape == (2, 2, 12, 16)
    # level-ish camera: pixels left of the principal point see y > 0 (class 0)
    cols = torch.arange(16)
    left_px = (cols < 7)[None, None, None].expand_as(valid)
    right_px = (cols > 8)[None, None, None].expand_as(valid)
    assert (out[:, :, 0][left_px & valid] > 0).float().mean() > 0.95
    assert (out[:, :, 1][right_px & valid] > 0).float().mean() > 0.95


def test_points_outside_extent_are_masked():
    K, T_bev_cam, T_ref_tgt, depth = _scene()
    depth[:, :, :, :4] = 200.0  # far beyond the grid
    depth[:, :, 0, 4:] = 0.0  # no depth
    _, valid = DepthRenderer(GRID)(_analytic_bev(), depth, K, T_ref_tgt, T_bev_cam)
    assert not valid[..., :4].any() and not valid[:, :, 0].any() and valid.any()


def test_gradients_reach_bev():
    K, T_bev_cam, T_ref_tgt, depth = _scene()
    bev = _analytic_bev().clone().requires_grad_()
    out, valid = DepthRenderer(GRID)(bev, depth, K, T_ref_tgt, T_bev_cam)
    (out * valid[:, :, None]).sum().backward()
    assert bev.grad.abs().sum() > 0


def test_depth_renderer_gradcheck():
    g = BEVGrid(x=(1.0, 9.0), y=(4.0, -4.0), resolution=1.0)
    K = intrinsics_from_hfov(70.0, 6, 4, dtype=torch.float64).expand(1, 1, 3, 3)
    T_bev_cam = CameraMount(height=1.5).T_bev_cam(torch.float64)[None]
    T = torch.eye(4, dtype=torch.float64).expand(1, 1, 4, 4)
    depth = torch.rand(1, 1, 4, 6, dtype=torch.float64) * 4 + 2
    bev = torch.randn(1, 2, *g.shape, dtype=torch.float64, requires_grad=True)
    r = DepthRenderer(g)
    assert torch.autograd.gradcheck(lambda b: r(b, depth, K, T, T_bev_cam)[0], (bev,))


def test_sampling_each_point_on_its_own_bev_equals_sampling_each_bev():
    from bevlab.render.sampling import sample_bev, sample_bev_at

    g = torch.Generator().manual_seed(0)
    B, C, M = 3, 4, 400
    bev = torch.randn(B, C, *GRID.shape, generator=g)
    # points over the whole grid and just inside its four edges, where bilinear taps fall
    # beyond a map (zero padding there, never the neighbouring map of the atlas)
    xy = torch.rand(M, 2, generator=g) * torch.tensor([32.0, -32.0]) + torch.tensor([1.0, 16.0])
    xy[:40, 1], xy[40:80, 1] = 15.99, -15.99
    xy[80:120, 0], xy[120:160, 0] = 1.01, 32.99
    sample = torch.randint(0, B, (M,), generator=g)
    pts = torch.cat([xy, torch.zeros(M, 1)], -1)
    uv = GRID.metric_to_normalized(xy)
    ours = sample_bev_at(bev, uv, sample)
    assert torch.equal(sample_bev_at(bev, uv, sample, chunks=3), ours)  # 400 = 3 x 134 - 2
    ref = torch.stack(
        [
            sample_bev(bev[b : b + 1], pts[i : i + 1][None], GRID)[0][0, :, 0]
            for i, b in enumerate(sample.tolist())
        ],
        1,
    )
    # equal up to float32 rounding of the longer atlas row (about 1e-5 px here)
    assert ours.shape == (C, M) and torch.allclose(ours, ref, atol=1e-4)
    # the gradient too, in float64
    b64 = bev[:, :2, :6, :5].double().requires_grad_()
    small = BEVGrid(x=(1.0, 4.0), y=(1.25, -1.25), resolution=0.5)
    uv64 = torch.rand(30, 2, dtype=torch.float64, generator=g) * 2 - 1
    s64 = torch.randint(0, B, (30,), generator=g)
    assert small.shape == (6, 5)
    for chunks in (1, 4):
        assert torch.autograd.gradcheck(lambda b, c=chunks: sample_bev_at(b, uv64, s64, c), (b64,))


def test_rendered_pixels_are_the_valid_pixels_of_the_dense_rendering():
    from bevlab.render.pixels import RenderedPixels

    K, T_bev_cam, T_ref_tgt, depth = _scene(B=3, S=2)
    depth[:, :, :3] = 200.0  # the top rows see beyond the grid
    bev = torch.randn(3, 4, *GRID.shape)
    r = DepthRenderer(GRID, z_band=(-1.0, 3.0))
    px = r.render_pixels(bev, depth, K, T_ref_tgt, T_bev_cam)
    out, valid = r(bev, depth, K, T_ref_tgt, T_bev_cam)
    assert px.values.shape == (4, int(valid.sum())) and not valid[:, :, :3].any()
    assert torch.equal(out.permute(2, 0, 1, 3, 4)[:, valid], px.values)
    assert not out.permute(2, 0, 1, 3, 4)[:, ~valid].any()
    again = RenderedPixels.from_dense(out, valid)
    assert torch.equal(again.index, px.index) and torch.equal(again.values, px.values)
    # per-pixel and per-class target data are taken at the same pixels, in the same order
    ids = torch.arange(3 * 2 * 12 * 16).view(3, 2, 12, 16)
    assert torch.equal(px.take(ids), ids.flatten()[valid.flatten()])
    per_class = ids[:, :, None].expand(3, 2, 4, 12, 16) * 10 + torch.arange(4).view(1, 1, 4, 1, 1)
    assert torch.equal(px.take(per_class), px.take(ids)[None] * 10 + torch.arange(4)[:, None])
    assert torch.equal(px.frame, px.index // (12 * 16))


def test_volumetric_with_step_density_equals_depth_rendering():
    K, T_bev_cam, T_ref_tgt, depth = _scene()
    bev = torch.randn(2, 3, *GRID.shape)
    bev = torch.nn.functional.avg_pool2d(bev, 9, 1, 4)  # smooth so sample placement matters little
    d_out, d_valid = DepthRenderer(GRID)(bev, depth, K, T_ref_tgt, T_bev_cam)
    near, far, m = 2.0, 20.0, 1024
    vol = VolumetricRenderer(GRID, StepDensity(), samples=m, near=near, far=far, chunk=64).eval()
    v_out, v_valid = vol(bev, depth, K, T_ref_tgt, T_bev_cam)
    both = d_valid & v_valid
    assert both.float().mean() > 0.9
    err = (d_out - v_out).abs().permute(0, 1, 3, 4, 2)[both]
    # the composited value is the BEV at the first sample behind the surface, at most one
    # disparity bin further: tolerance = max BEV slope (per metre) x the largest bin length
    bin_m = depth.max() ** 2 * (1 / near - 1 / far) / m * 1.1
    slope = max(
        (bev[..., 1:, :] - bev[..., :-1, :]).abs().max(), (bev[..., 1:] - bev[..., :-1]).abs().max()
    )
    slope = slope / GRID.resolution
    assert err.max() <= slope * bin_m + 1e-4, (err.max(), slope * bin_m)


def test_world_occupancy_of_a_wall_equals_depth_rendering_at_the_wall():
    """Voxels at x >= 10 m occupied: the volumetric render with WorldOccupancy equals the
    depth render with each ray's depth at the wall (where the ray meets it in the band)."""
    B, H, W = 1, 12, 16
    K = intrinsics_from_hfov(70.0, W, H).expand(B, 1, 3, 3)
    T_bev_cam = CameraMount(height=1.5, pitch=-3.0).T_bev_cam()[None]
    T = torch.eye(4).expand(B, 1, 4, 4)
    Z = 8
    occ = torch.zeros(B, Z, *GRID.shape, dtype=torch.bool)
    occ[:, :, round((10.0 - GRID.x[0]) / GRID.resolution) :] = True
    # z-depth at which each pixel's ray reaches x = 10 in the BEV frame
    px = torch.stack(
        torch.meshgrid(torch.arange(W) + 0.5, torch.arange(H) + 0.5, indexing="xy"), -1
    )
    rays = torch.cat([px, torch.ones(H, W, 1)], -1) @ torch.linalg.inv(K[0, 0]).T  # z = 1
    a = rays @ T_bev_cam[0, :3, :3].T[:, 0]
    depth = ((10.0 - T_bev_cam[0, 0, 3]) / a).clamp(min=0)[None, None]
    bev = torch.nn.functional.avg_pool2d(torch.randn(B, 3, *GRID.shape), 9, 1, 4)
    d_out, d_valid = DepthRenderer(GRID)(bev, depth, K, T, T_bev_cam)
    near, far, m = 2.0, 20.0, 1024
    vol = VolumetricRenderer(GRID, WorldOccupancy(), samples=m, near=near, far=far, chunk=64).eval()
    v_out, v_valid = vol(bev, depth, K, T, T_bev_cam, occupancy=occ)
    both = d_valid & v_valid
    assert both.float().mean() > 0.25  # rays that meet the wall inside the z band
    err = (d_out - v_out).abs().permute(0, 1, 3, 4, 2)[both]
    bin_m = depth.max() ** 2 * (1 / near - 1 / far) / m * 1.1 + GRID.resolution
    slope = max(
        (bev[..., 1:, :] - bev[..., :-1, :]).abs().max(), (bev[..., 1:] - bev[..., :-1]).abs().max()
    )
    assert err.max() <= slope / GRID.resolution * bin_m + 1e-4
    with pytest.raises(ValueError, match="renderer=volumetric_world"):
        vol(bev, depth, K, T, T_bev_cam)


def _face_scene(multilabel: bool):
    """A level camera whose every pixel sees a vertical face 10 m ahead (x = 10 m, the
    near edge of a footprint of class 0 reaching to x = 12 m); the left half of the image
    is labelled class 0 (an object), the right half class 1 (layout)."""
    B, S, H, W = 1, 1, 6, 8
    K = intrinsics_from_hfov(60.0, W, H).expand(B, S, 3, 3)
    T_bev_cam = CameraMount(height=1.5, pitch=0.0).T_bev_cam().expand(B, 4, 4)
    T = torch.eye(4).expand(B, S, 4, 4)
    depth = torch.full((B, S, H, W), 10.0)
    x = GRID.cell_centres()[..., 0]
    footprint = (x > 10) & (x < 12)
    bev = torch.stack([footprint, ~footprint]).float()[None] * 10 - 5  # (1, 2, Hb, Wb)
    ids = torch.ones(B, S, H, W, dtype=torch.long)
    ids[..., : W // 2] = 0
    sem = torch.stack([ids == 0, ids == 1], 2) if multilabel else ids
    return bev, depth, K, T, T_bev_cam, sem, ids


@pytest.mark.parametrize("multilabel", [True, False])
@pytest.mark.parametrize("reduce", ["mean", "max"])
def test_object_segments_sample_the_footprint_behind_a_visible_face(multilabel, reduce):
    from bevlab.render.segments import ObjectSegments

    bev, depth, K, T, T_bev_cam, sem, ids = _face_scene(multilabel)
    plain = DepthRenderer(GRID, multilabel=multilabel)
    seg = ObjectSegments({"a": 2.0}, ["a", "b"], samples=4, reduce=reduce)
    aware = DepthRenderer(GRID, multilabel=multilabel, segments=seg)
    base = plain.render_pixels(bev, depth, K, T, T_bev_cam)
    px = aware.render_pixels(bev, depth, K, T, T_bev_cam, tgt_semantics=sem)
    assert torch.equal(px.index, base.index)
    obj = px.take(ids) == 0
    # the surface point lies on the footprint's edge (half in, half out: logit 0); the
    # segment's points (0.25 .. 1.75 m behind it along the ray) are inside the footprint,
    # the first one's bilinear taps partly in the cell before it on oblique rays
    assert base.values[0, obj].abs().max() < 1e-4
    assert (px.values[0, obj] > 4.8).all() and (px.values[1, obj] < -4.4).all()
    assert torch.equal(px.values[:, ~obj], base.values[:, ~obj])  # layout pixels unchanged


def test_object_segments_off_the_grid_and_gradients():
    from bevlab.render.segments import ObjectSegments

    bev, depth, K, T, T_bev_cam, sem, ids = _face_scene(True)
    depth[..., 0] = 32.8  # the segment of these pixels leaves the grid (x <= 33 m)
    depth[..., 1] = 33.0 - 1e-3  # ... at once: they keep their surface point
    aware = DepthRenderer(GRID, segments=ObjectSegments({"a": 2.0}, ["a", "b"], samples=4))
    plain = DepthRenderer(GRID)
    px = aware.render_pixels(bev, depth, K, T, T_bev_cam, tgt_semantics=sem)
    base = plain.render_pixels(bev, depth, K, T, T_bev_cam)
    col = px.index % 8
    # one of four points (32.8 + 0.25 m) is inside: its value alone
    near_edge = base.values.new_tensor([-5.0, 5.0])[:, None]
    assert torch.allclose(px.values[:, col == 0], near_edge, atol=1e-4)
    assert torch.equal(px.values[:, col == 1], base.values[:, col == 1])
    with pytest.raises(ValueError, match="tgt_semantics"):
        aware.render_pixels(bev, depth, K, T, T_bev_cam)

    g = BEVGrid(x=(1.0, 9.0), y=(4.0, -4.0), resolution=1.0)
    K64 = intrinsics_from_hfov(70.0, 6, 4, dtype=torch.float64).expand(1, 1, 3, 3)
    T_bev_cam64 = CameraMount(height=1.5).T_bev_cam(torch.float64)[None]
    T64 = torch.eye(4, dtype=torch.float64).expand(1, 1, 4, 4)
    d64 = torch.rand(1, 1, 4, 6, dtype=torch.float64) * 4 + 2
    labels = torch.randint(0, 2, (1, 1, 4, 6))
    b64 = torch.randn(1, 2, *g.shape, dtype=torch.float64, requires_grad=True)
    for reduce in ("mean", "max"):
        r = DepthRenderer(
            g, multilabel=False, segments=ObjectSegments({"a": 1.5}, ["a", "b"], 3, reduce)
        )
        f = lambda b, r=r: r(b, d64, K64, T64, T_bev_cam64, tgt_semantics=labels)[0]  # noqa: E731
        assert torch.autograd.gradcheck(f, (b64,))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"extent_m": {"z": 1.0}}, "not classes"),
        ({"extent_m": {"a": -1.0}}, "metres >= 0"),
        ({"samples": 0}, "samples"),
        ({"reduce": "median"}, "reduce"),
    ],
)
def test_object_segments_refuse_bad_settings(kwargs, match):
    from bevlab.render.segments import ObjectSegments

    args = {"extent_m": {"a": 1.0}, "class_names": ["a", "b"]} | kwargs
    with pytest.raises(ValueError, match=match):
        ObjectSegments(**args)


def test_object_segments_pixel_extent_is_the_longest_extent_of_a_pixels_classes():
    from bevlab.render.segments import ObjectSegments

    g = torch.Generator().manual_seed(0)
    seg = ObjectSegments({"car": 2.0, "person": 0.5}, ["road", "car", "person"])
    sem = torch.rand(2, 3, 3, 4, 5, generator=g) > 0.5  # (B, S, C, H, W) multilabel
    index = torch.randperm(2 * 3 * 4 * 5, generator=g)[:50].sort().values
    per_pixel = (sem * torch.tensor([0.0, 2.0, 0.5]).view(1, 1, 3, 1, 1)).amax(2)
    assert torch.equal(seg.pixel_extent(sem, True, index), per_pixel.reshape(-1)[index])
    ids = torch.randint(0, 3, (2, 3, 4, 5), generator=g)
    ids[0, 0, 0] = 255  # ignored: no segment
    expected = torch.tensor([0.0, 2.0, 0.5])[ids.clamp(max=2)] * (ids != 255)
    assert torch.equal(seg.pixel_extent(ids, False, index), expected.reshape(-1)[index])
