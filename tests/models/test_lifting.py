import pytest
import torch

from bevlab.geometry import BEVGrid, CameraMount, intrinsics_from_hfov
from bevlab.models.baselines import IPM
from bevlab.models.depth_lifting import DepthWeightedLifting
from bevlab.models.lifting import FRAMES, VoxelLifting
from bevlab.models.splat_lifting import SplatLifting

GRID = BEVGrid(x=(1.0, 33.0), y=(16.0, -16.0), resolution=0.5, z=(0.0, 2.0))
H, W = 48, 96
K = intrinsics_from_hfov(70.0, W, H)[None]


def test_left_half_of_image_lifts_to_left_of_bev():
    feats = torch.zeros(1, 1, H // 4, W // 4)
    feats[..., : W // 8] = 1.0  # left image half
    out = VoxelLifting(GRID, 1, 4)(feats, K, CameraMount(height=1.5).T_bev_cam()[None], (H, W))
    Wb = GRID.shape[1]
    left, right = out[..., : Wb // 2 - 1], out[..., Wb // 2 + 1 :]
    # column 0 is the leftmost (PON convention); bilinear sampling leaks a little past the centre
    assert left.sum() > 0 and right.sum() < 0.02 * left.sum()


def test_camera_and_gravity_lifting_agree_level_and_differ_pitched():
    feats = torch.randn(1, 2, H // 4, W // 4)
    g, c = VoxelLifting(GRID, 2, 4, "gravity"), VoxelLifting(GRID, 2, 4, "camera")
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
    g = VoxelLifting(ground, 1, 1, "gravity")(feats, K, pitched, (H, W))[
        0, 0, 5:40, GRID.shape[1] // 2
    ]
    c = VoxelLifting(ground, 1, 1, "camera")(feats, K, pitched, (H, W))[
        0, 0, 5:40, GRID.shape[1] // 2
    ]
    assert ((g - x).abs() / x).max() < 0.05
    assert ((c - x).abs() / x).max() > 0.2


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


# The learned liftings, driven through their geometric core with a given depth distribution.
D = 64
NEAR, FAR = 0.5, 40.0


def _depth_lifting(grid, frame="gravity"):
    return DepthWeightedLifting(grid, 1, 1, 4, D, (NEAR, FAR), 0, frame)


def _splat(grid, frame="gravity"):
    return SplatLifting(grid, 1, 1, D, (NEAR, FAR), frame)


def _uniform(Hf, Wf):
    return torch.full((1, D, Hf, Wf), 1.0 / D)


def test_learned_liftings_keep_the_left_image_half_on_the_left():
    Hf, Wf = H // 4, W // 4
    feats = torch.zeros(1, 1, Hf, Wf)
    feats[..., : Wf // 2] = 1.0
    T = CameraMount(height=1.5).T_bev_cam()[None]
    vol = _depth_lifting(GRID).sample(feats, _uniform(Hf, Wf), K, T, (H, W)).sum(2)
    bev = _splat(GRID).splat(_uniform(Hf, Wf), feats, K, T, (H, W))
    Wb = GRID.shape[1]
    for out in (vol, bev):
        left, right = out[..., : Wb // 2 - 1], out[..., Wb // 2 + 1 :]
        assert left.sum() > 0 and right.sum() < 0.02 * left.sum()


@pytest.mark.parametrize("make", [_depth_lifting, _splat], ids=["skyeye", "lss"])
def test_learned_liftings_camera_and_gravity_agree_level_and_differ_pitched(make):
    torch.manual_seed(0)
    Hf, Wf = H // 4, W // 4
    feats, p = torch.rand(1, 1, Hf, Wf), torch.rand(1, D, Hf, Wf).softmax(1)
    g, c = make(GRID, "gravity"), make(GRID, "camera")

    def run(m, T):
        if isinstance(m, DepthWeightedLifting):
            return m.sample(feats, p, K, T, (H, W))
        return m.splat(p, feats, K, T, (H, W))

    level = CameraMount(height=1.5).T_bev_cam()[None]
    assert torch.allclose(run(g, level), run(c, level), atol=1e-5)
    pitched = CameraMount(height=1.5, pitch=-10.0).T_bev_cam()[None]
    assert not torch.allclose(run(g, pitched), run(c, pitched), atol=1e-3)


def _oracle_ground(T, Hf, Wf):
    """z-depth (Hf, Wf) at which each feature pixel's ray meets flat ground (0 where it
    does not): the synthetic world's oracle depth of a flat street."""
    from bevlab.geometry import pixel_grid, pixel_rays

    px = (pixel_grid(Hf, Wf) + 0.5) * torch.tensor([W / Wf, H / Hf]) - 0.5
    rays = pixel_rays(px.reshape(-1, 2), K[0])  # z = 1: t along it is z-depth
    down = (rays @ T[0, :3, :3].T)[:, 2]
    return torch.where(down < 0, -T[0, 2, 3] / down, torch.zeros_like(down)).reshape(Hf, Wf)


def _one_hot(depth):
    """(1, D, Hf, Wf) all mass in the bin of each pixel's depth (none where depth is 0)."""
    k = ((depth - NEAR) / (FAR - NEAR) * D).floor().long()
    ok = (depth > NEAR) & (k < D)
    p = torch.nn.functional.one_hot(k.clamp(0, D - 1), D).permute(2, 0, 1).float()
    return (p * ok)[None]


def test_gravity_learned_liftings_keep_ground_at_zero_for_pitched_camera():
    ground = BEVGrid(x=GRID.x, y=GRID.y, resolution=GRID.resolution, z=(-0.25, 0.25))
    pitched = CameraMount(height=1.5, pitch=-10.0).T_bev_cam()[None]
    Hf, Wf = H // 2, W // 2
    p = _one_hot(_oracle_ground(pitched, Hf, Wf))
    ones = torch.ones(1, 1, Hf, Wf)
    # splat: the mass of ground pixels lands in the ground band only with gravity lifting
    kept = {f: _splat(ground, f).splat(p, ones, K, pitched, (H, W)).sum() for f in FRAMES}
    assert kept["gravity"] > 0.8 * p.sum() and kept["camera"] < 0.5 * kept["gravity"]
    # voxel sampling: ground voxels read high depth probability only with gravity lifting
    ground_1 = BEVGrid(x=GRID.x, y=GRID.y, resolution=GRID.resolution, z=(-0.01, 0.01))
    w = {
        f: DepthWeightedLifting(ground_1, 1, 1, 1, D, (NEAR, FAR), 0, f).sample(
            ones, p, K, pitched, (H, W)
        )
        for f in FRAMES
    }
    seen = w["gravity"] > 0  # near cells: far rows of pixels are many depth bins apart
    assert seen.float().mean() > 0.1
    assert w["camera"][seen].mean() < 0.5 * w["gravity"][seen].mean()


def test_skyeye_lifting_on_coarser_voxels_upsamples_to_the_grid():
    """SkyEye's voxels are 8 x 8 of its label cells: the volume is built at that size and
    its BEV upsampled to the grid; voxels no larger than a cell change nothing."""
    grid = BEVGrid(x=(0.0, 8.0), y=(4.0, -4.0), resolution=0.5)
    coarse = DepthWeightedLifting(grid, 8, channels=4, z_bins=2, voxel_resolution=2.0)
    fine = DepthWeightedLifting(grid, 8, channels=4, z_bins=2, voxel_resolution=0.4)
    assert coarse.grid.shape == (4, 4) and fine.grid.shape == grid.shape == (16, 16)
    K = intrinsics_from_hfov(90.0, 32, 16)[None]
    T = CameraMount(height=1.5).T_bev_cam()[None]
    out = coarse(torch.rand(1, 8, 4, 8), K, T, (16, 32))
    assert out.shape == (1, 4, 16, 16)
    with pytest.raises(ValueError, match="voxel_resolution=1.5: the BEV grid"):
        DepthWeightedLifting(grid, 8, voxel_resolution=1.5)


def test_skyeye_3d_convolutions_run_channels_last_and_return_nchw():
    """The volume and the 3D convolutions' weights are channels-last (oneDNN's fast layout
    for few channels) and compute what NCDHW does; the BEV map leaves contiguous (NCHW),
    the layout the 2D decoder is fastest in."""
    grid = BEVGrid(x=(0.0, 8.0), y=(4.0, -4.0), resolution=0.5)
    torch.manual_seed(0)
    lift = DepthWeightedLifting(grid, 8, channels=4, z_bins=2).eval()
    conv = lift.refine[0][0]
    assert conv.weight.is_contiguous(memory_format=torch.channels_last_3d)
    K = intrinsics_from_hfov(90.0, 32, 16)[None]
    T = CameraMount(height=1.5).T_bev_cam()[None]
    feats = torch.rand(1, 8, 4, 8)
    assert lift(feats, K, T, (16, 32)).is_contiguous()
    vol = lift.sample(lift.reduce(feats), lift.depth_distribution(feats), K, T, (16, 32))
    channels_last = conv(vol.contiguous(memory_format=torch.channels_last_3d))
    ncdhw = torch.nn.functional.conv3d(vol.contiguous(), conv.weight.contiguous(), padding=1)
    assert channels_last.abs().max() > 0
    assert torch.allclose(channels_last, ncdhw, atol=1e-5)
