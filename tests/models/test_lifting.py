import torch

from bevlab.geometry import BEVGrid, CameraMount, intrinsics_from_hfov
from bevlab.models.baselines import IPM
from bevlab.models.lifting import VoxelLifting
from bevlab.models.simple_bev import SimpleBEV

GRID = BEVGrid(x=(1.0, 33.0), y=(16.0, -16.0), resolution=0.5, z=(0.0, 2.0))
H, W = 48, 96
K = intrinsics_from_hfov(70.0, W, H)[None]


def test_left_half_of_image_lifts_to_left_of_bev():
    feats = torch.zeros(1, 1, H // 4, W // 4)
    feats[..., : W // 8] = 1.0  # left image half
    out = VoxelLifting(GRID, 4)(feats, K, CameraMount(height=1.5).T_bev_cam()[None], (H, W))
    Wb = GRID.shape[1]
    left, right = out[..., : Wb // 2 - 1], out[..., Wb // 2 + 1 :]
    # column 0 is the leftmost (PON convention); bilinear sampling leaks a little past the centre
    assert left.sum() > 0 and right.sum() < 0.02 * left.sum()


def test_camera_and_gravity_lifting_agree_level_and_differ_pitched():
    feats = torch.randn(1, 2, H // 4, W // 4)
    g, c = VoxelLifting(GRID, 4, "gravity"), VoxelLifting(GRID, 4, "camera")
    level = CameraMount(height=1.5).T_bev_cam()[None]
    assert torch.allclose(g(feats, K, level, (H, W)), c(feats, K, level, (H, W)), atol=1e-5)
    pitched = CameraMount(height=1.5, pitch=-10.0).T_bev_cam()[None]
    assert not torch.allclose(g(feats, K, pitched, (H, W)), c(feats, K, pitched, (H, W)), atol=1e-3)


def test_gravity_lifting_keeps_ground_at_zero_for_pitched_camera():
    # each pixel carries the forward distance at which its ray meets the ground (the
    # world's oracle geometry for flat ground); a voxel layer at z = 0 must read back its
    # own x with gravity lifting, while a camera-aligned grid reads the wrong distances
    pitched = CameraMount(height=1.5, pitch=-10.0).T_bev_cam()[None]
    from bevlab.geometry import pixel_grid, pixel_rays

    Hf, Wf = H, W
    rays = pixel_rays(pixel_grid(Hf, Wf).reshape(-1, 2), K[0]) @ pitched[0, :3, :3].T
    t = torch.where(rays[:, 2] < 0, -1.5 / rays[:, 2], torch.zeros_like(rays[:, 2]))
    feats = (t * rays[:, 0]).reshape(1, 1, Hf, Wf)
    ground = BEVGrid(x=GRID.x, y=GRID.y, resolution=GRID.resolution, z=(-0.25, 0.25))
    x = ground.cell_centres()[5:40, GRID.shape[1] // 2, 0]
    g = VoxelLifting(ground, 1, "gravity")(feats, K, pitched, (H, W))[
        0, 0, 5:40, GRID.shape[1] // 2
    ]
    c = VoxelLifting(ground, 1, "camera")(feats, K, pitched, (H, W))[0, 0, 5:40, GRID.shape[1] // 2]
    assert ((g - x).abs() / x).max() < 0.05
    assert ((c - x).abs() / x).max() > 0.2


def test_simple_bev_shape_and_gradients():
    m = SimpleBEV(GRID, num_classes=5, feat_channels=8, z_bins=4, bev_width=8)
    out = m(
        torch.rand(2, 3, H, W),
        K.expand(2, 3, 3),
        CameraMount(height=1.5).T_bev_cam().expand(2, 4, 4),
    )
    assert out.shape == (2, 5, *GRID.shape)
    out.mean().backward()
    for name, p in m.named_parameters():
        assert p.grad is not None, name


def test_ipm_of_flat_ground_labels_is_exact():
    # PV ids from the exact flat-ground geometry: class 0 left of y = 0, class 1 right
    T = CameraMount(height=1.5, pitch=-5.0).T_bev_cam()[None]
    from bevlab.geometry import pixel_grid, pixel_rays

    rays = pixel_rays(pixel_grid(H, W).reshape(-1, 2), K[0]) @ T[0, :3, :3].T
    t = -T[0, 2, 3] / rays[:, 2]
    y = T[0, 1, 3] + t * rays[:, 1]
    ids = torch.where(y > 0, 0, 1).reshape(1, H, W)
    valid = (rays[:, 2] < 0).reshape(1, H, W)
    out = IPM(GRID, 2, multilabel=False)(ids, valid, K, T)
    cells = GRID.cell_centres()
    want = torch.where(cells[..., 1] > 0, 0, 1)
    seen = out.max(1).values > 0
    assert seen.float().mean() > 0.3
    assert ((out.argmax(1)[0] == want) | ~seen[0]).float().mean() > 0.98
