import math

import pytest
import torch
import torch.nn.functional as F

from bevlab.geometry import (
    BEVGrid,
    CameraMount,
    apply_homography,
    ground_homography,
    intrinsics_from_hfov,
    invert,
    points_to_bev,
    project,
    transform_points,
)

GRID = BEVGrid(x=(1.0, 33.0), y=(16.0, -16.0), resolution=0.5)


def test_shape_and_point_to_cell():
    assert GRID.shape == (64, 64)
    rc, inside = GRID.metric_to_cell(
        torch.tensor([[1.2, 15.9], [32.9, -15.9], [10.0, 0.1], [0.5, 0.0]])
    )
    assert rc[:3].tolist() == [[0, 0], [63, 63], [18, 31]]
    assert inside.tolist() == [True, True, True, False]
    uv = GRID.metric_to_normalized(torch.tensor([[1.0, 16.0], [33.0, -16.0], [17.0, 0.0]]))
    assert torch.allclose(uv, torch.tensor([[-1.0, -1.0], [1.0, 1.0], [0.0, 0.0]]))


def test_index_metric_roundtrip():
    rc = torch.rand(100, 2) * 64
    assert torch.allclose(GRID.metric_to_index(GRID.index_to_metric(rc)), rc, atol=1e-4)


def test_grid_sample_at_cell_centres_is_exact():
    values = torch.randn(1, 3, *GRID.shape)
    uv = GRID.metric_to_normalized(GRID.cell_centres())[None]
    out = F.grid_sample(values, uv, mode="bilinear", align_corners=False)
    assert torch.allclose(out, values, atol=1e-6)


def test_bad_grid_raises():
    with pytest.raises(ValueError, match="left > right"):
        BEVGrid(x=(1, 33), y=(-16, 16), resolution=0.5)
    with pytest.raises(ValueError, match="resolution"):
        BEVGrid(x=(1, 33), y=(16, -16), resolution=0.0)


@pytest.mark.parametrize("pitch", [-10.0, 0.0, 7.0])
@pytest.mark.parametrize("roll", [0.0, 5.0])
def test_homography_matches_projection(pitch, roll):
    K = intrinsics_from_hfov(90, 200, 100, dtype=torch.float64)
    T_bev_cam = CameraMount(height=1.6, roll=roll, pitch=pitch, yaw=3.0, x=0.5, y=0.2).T_bev_cam(
        torch.float64
    )
    ground = torch.stack(
        [
            torch.rand(30, dtype=torch.float64) * 30 + 5,
            torch.rand(30, dtype=torch.float64) * 10 - 5,
        ],
        -1,
    )
    H = ground_homography(K, T_bev_cam)
    px_h, w = apply_homography(H, ground)
    x_cam = transform_points(
        invert(T_bev_cam), torch.cat([ground, torch.zeros(30, 1, dtype=torch.float64)], -1)
    )
    px_p, z = project(x_cam, K)
    assert (w > 0).all() and torch.allclose(px_h, px_p, atol=1e-8)


def test_pitched_camera_keeps_ground_at_zero():
    # a ray from a pitched camera that hits the ground at z=0 in the BEV frame
    T = CameraMount(height=1.5, pitch=-10.0).T_bev_cam(torch.float64)
    # camera centre at (0, 0, 1.5), optical axis points down by 10 degrees
    axis = T[:3, :3] @ torch.tensor([0, 0, 1.0], dtype=torch.float64)
    assert math.isclose(math.degrees(math.asin(axis[2].item())), -10.0, abs_tol=1e-9)
    t_hit = 1.5 / math.sin(math.radians(10.0))
    p_bev = points_to_bev(torch.tensor([[0, 0, t_hit]], dtype=torch.float64), T)
    assert abs(p_bev[0, 2].item()) < 1e-9 and math.isclose(
        p_bev[0, 0].item(), 1.5 / math.tan(math.radians(10))
    )


def test_level_mount_is_axis_permutation():
    T = CameraMount(height=2.0).T_bev_cam()
    p = points_to_bev(torch.tensor([[1.0, 0.5, 10.0]]), T)  # right 1, down 0.5, forward 10
    assert torch.allclose(p, torch.tensor([[10.0, -1.0, 1.5]]))
    assert torch.allclose(
        CameraMount(height=2.0, yaw=90).T_bev_cam()[:3, :3] @ torch.tensor([0, 0, 1.0]),
        torch.tensor([0.0, 1.0, 0.0]),
        atol=1e-6,
    )


def test_points_to_bev_gradcheck():
    T = CameraMount(height=1.5, pitch=5.0).T_bev_cam(torch.float64)
    x = torch.randn(4, 3, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda p: points_to_bev(p, T), (x,))


def test_cells_in_a_label_grid_windows_and_coarsens():
    labels = BEVGrid(x=(0.0, 8.0), y=(4.0, -4.0), resolution=0.5)  # 16 x 16
    rows, cols = BEVGrid(x=(1.0, 5.0), y=(2.0, -2.0), resolution=1.0).cells_in(labels)
    # a 1 m cell covers two 0.5 m label cells; its centre is in the second one
    assert rows.tolist() == [3, 5, 7, 9] and cols.tolist() == [5, 7, 9, 11]
    same = BEVGrid(x=(0.5, 1.5), y=(4.0, 3.0), resolution=0.5).cells_in(labels)
    assert same[0].tolist() == [1, 2] and same[1].tolist() == [0, 1]
    with pytest.raises(ValueError, match="not on whole cells"):
        BEVGrid(x=(0.25, 4.25), y=(2.0, -2.0), resolution=1.0).cells_in(labels)
    with pytest.raises(ValueError, match="not on whole cells"):
        BEVGrid(x=(0.0, 3.0), y=(2.0, -1.0), resolution=0.75).cells_in(labels)
    with pytest.raises(ValueError, match="not inside the label grid"):
        BEVGrid(x=(0.0, 9.0), y=(2.0, -2.0), resolution=0.5).cells_in(labels)
