import math

import pytest
import torch
from torch import nn

from bevlab.geometry import BEVGrid, CameraMount, intrinsics_from_hfov, scale_intrinsics
from bevlab.lit.density_task import DensityFieldTask, upsample_strided
from bevlab.models.backbones import ImageEncoder
from bevlab.render import DepthRenderer, VolumetricRenderer
from bevlab.render.density import DensityField, FieldDensity
from bevlab.render.density.photometric import photometric_error, warp_source

GRID = BEVGrid(x=(1.0, 33.0), y=(16.0, -16.0), resolution=0.5)


@pytest.fixture(scope="module")
def shared_smoke_batch(tmp_path_factory):
    """One training batch of the smoke KITTI-360-like world at 128x48 px in density mode
    (targets t-1, t, t+1 with the world's true depth)."""
    from bevlab.jobs import build_job
    from tests.helpers import smoke_cache, smoke_config

    tmp = tmp_path_factory.mktemp("density")
    cfg = smoke_config(
        tmp,
        [
            "+experiment=density_field",
            "dataset=synthetic_kitti360",
            "ablation.targets.depth_source=gt",
            "data.batch_size=4",
            "dataset.world.width=128",  # texture a field can match from frame to frame
            "dataset.world.height=48",
        ],
        cache=smoke_cache(),
    )
    dm = build_job(cfg, "density").datamodule
    dm.prepare_data()
    dm.setup("fit")
    return next(iter(dm.train_dataloader()))


class StepField(nn.Module):
    """A field whose 'image' is its depth map: density 1e4 / m behind the pixel's depth."""

    near, far = 2.0, 20.0

    def encode(self, image):
        return image[:, :1]

    ray_features = staticmethod(DensityField.ray_features)

    def densities(self, ray_feats, uv, z):
        return (z >= ray_feats).to(z.dtype) * 1e4


def _scene(B=2, S=2, H=12, W=16):
    K = intrinsics_from_hfov(70.0, W, H).expand(B, S, 3, 3)
    T_bev_cam = CameraMount(height=1.5, pitch=-3.0).T_bev_cam().expand(B, 4, 4)
    T_ref_tgt = torch.eye(4).expand(B, S, 4, 4).clone()
    T_ref_tgt[:, 1, 2, 3] = 2.0
    depth = torch.rand(B, S, H, W) * 15 + 3
    return K, T_bev_cam, T_ref_tgt, depth


def _checkpoint(tmp_path, module):
    path = tmp_path / "field.ckpt"
    torch.save({"state_dict": {f"field.{k}": v for k, v in module.state_dict().items()}}, path)
    return str(path)


@pytest.mark.parametrize("stride", [1, 2])
def test_step_field_through_the_field_interface_equals_depth_rendering(tmp_path, stride):
    K, T_bev_cam, T_ref_tgt, depth = _scene()
    bev = torch.nn.functional.avg_pool2d(torch.randn(2, 3, *GRID.shape), 9, 1, 4)
    d_out, d_valid = DepthRenderer(GRID)(bev, depth, K, T_ref_tgt, T_bev_cam)
    images = depth[:, :, None].expand(-1, -1, 3, -1, -1)  # the StepField reads depth as image
    source = FieldDensity(StepField(), _checkpoint(tmp_path, StepField()))
    vol = VolumetricRenderer(
        GRID, source, samples=1024, near=2.0, far=20.0, chunk=64, ray_stride=stride
    ).eval()
    v_out, v_valid = vol(bev, depth, K, T_ref_tgt, T_bev_cam, tgt_image=images)
    assert v_out.shape[-2:] == (math.ceil(12 / stride), math.ceil(16 / stride))
    d_out, d_valid = d_out[..., ::stride, ::stride], d_valid[..., ::stride, ::stride]
    both = d_valid & v_valid
    assert both.float().mean() > 0.9
    err = (d_out - v_out).abs().permute(0, 1, 3, 4, 2)[both]
    bin_m = depth.max() ** 2 * (1 / 2.0 - 1 / 20.0) / 1024 * 1.1
    slope = max(
        (bev[..., 1:, :] - bev[..., :-1, :]).abs().max(), (bev[..., 1:] - bev[..., :-1]).abs().max()
    )
    assert err.max() <= slope / GRID.resolution * bin_m + 1e-4


def _field():
    enc = ImageEncoder("resnet18", out_indices=(1, 2), out_channels=8)
    return DensityField(enc, hidden=16, layers=2, frequencies=2, near=1.0, far=40.0)


def test_field_checkpoint_errors_name_the_file_and_keys(tmp_path):
    with pytest.raises(
        FileNotFoundError,
        match=r"renderer.density.checkpoint: .*nope.ckpt does not exist.*density_field",
    ):
        FieldDensity(_field(), str(tmp_path / "nope.ckpt"))
    other = DensityField(
        ImageEncoder("resnet18", out_indices=(1, 2), out_channels=8), hidden=32, frequencies=2
    )
    with pytest.raises(
        ValueError, match=r"field.ckpt: the density field checkpoint does not match.*ray_in.weight"
    ):
        FieldDensity(_field(), _checkpoint(tmp_path, other))
    unchecked = FieldDensity(_field(), None)
    with pytest.raises(ValueError, match="renderer.density.checkpoint is null"):
        unchecked.prepare(torch.zeros(1, 1, 3, 8, 8), torch.zeros(4, 2), (8, 8))
    loaded = FieldDensity(_field(), _checkpoint(tmp_path, _field()))
    with pytest.raises(ValueError, match="renderer=volumetric_field"):
        loaded.prepare(None, torch.zeros(4, 2), (8, 8))


def test_field_is_frozen_and_stays_in_eval_mode(tmp_path):
    source = FieldDensity(_field(), _checkpoint(tmp_path, _field()))
    source.train()
    assert not source.field.training
    assert not any(p.requires_grad for p in source.parameters())


def test_field_densities_are_positive_and_depend_on_depth():
    f = _field().eval()
    image = torch.rand(2, 3, 32, 64)
    uv = torch.rand(2, 10, 2) * 2 - 1
    z = torch.linspace(1.5, 30, 7).expand(2, 10, 7)
    sigma = f.densities(f.ray_features(f.encode(image), uv), uv, z)
    assert sigma.shape == (2, 10, 7) and (sigma > 0).all()
    assert (sigma[..., 1:] - sigma[..., :-1]).abs().sum() > 0


def test_warp_with_a_known_baseline_recovers_the_reference_view():
    """A fronto-parallel wall at 10 m; the source camera 1 m to the right sees it shifted by
    f * 1 / 10 pixels to the left: warping the source at the true depth gives the reference,
    and a wrong depth a larger photometric error."""
    H, W = 16, 48
    K = intrinsics_from_hfov(60.0, W, H)[None]
    f = K[0, 0, 0].item()
    u = torch.arange(W, dtype=torch.float32)
    pattern = lambda x: 0.5 + 0.4 * torch.sin(x / 3.0)  # noqa: E731
    ref = pattern(u).expand(1, 3, H, W).contiguous()
    shift = f * 1.0 / 10.0
    src = pattern(u + shift).expand(1, 3, H, W).contiguous()
    T_ref_src = torch.eye(4)[None].clone()
    T_ref_src[0, 0, 3] = 1.0  # source camera at x = +1 m in the reference frame
    warped, valid = warp_source(src, torch.full((1, H, W), 10.0), K, K, T_ref_src)
    # the leftmost reference columns are outside the source image
    assert valid[..., math.ceil(shift) + 1 :].all() and not valid[..., 0].any()
    assert (warped - ref)[..., valid[0]].abs().max() < 0.02
    wrong, _ = warp_source(src, torch.full((1, H, W), 5.0), K, K, T_ref_src)
    assert (
        photometric_error(ref, warped)[valid].mean() < photometric_error(ref, wrong)[valid].mean()
    )


def test_upsampling_strided_values_is_exact_at_the_strided_pixels():
    x = torch.rand(1, 1, 5, 6)
    up = upsample_strided(x, 4, 18, 23)
    assert up.shape == (1, 1, 18, 23)
    torch.testing.assert_close(up[..., ::4, ::4], x)
    torch.testing.assert_close(up[..., 2, 0], (x[..., 0, 0] + x[..., 1, 0]) / 2)


@pytest.mark.slow  # about 25 s
def test_field_depth_and_photometric_loss_fall_when_overfitting_a_sequence(shared_smoke_batch):
    """The field learns geometry from view synthesis alone: on one batch of the synthetic
    world the photometric loss and the depth error (AbsRel inside 3-50 m) both fall."""
    torch.manual_seed(0)
    batch = shared_smoke_batch
    task = DensityFieldTask(_field(), samples=24, ray_stride=2)
    opt = torch.optim.Adam(task.field.parameters(), lr=1e-3)

    def evaluate():
        task.eval()
        with torch.no_grad():
            out = task._losses(batch)
            task.update_depth_metrics(task.render_depth(batch["image"], batch["K"]), batch)
        task.train()
        return float(out["photometric"]), task.depth_metrics()["val/depth/abs_rel"]

    loss0, err0 = evaluate()
    for _ in range(120):
        out = task._losses(batch)
        opt.zero_grad()
        (out["photometric"] + 1e-3 * out["smoothness"]).backward()
        opt.step()
    loss1, err1 = evaluate()
    assert loss1 < 0.8 * loss0, (loss0, loss1)
    assert err1 < 0.95 * err0, (err0, err1)


def test_resizing_the_image_keeps_the_questions_asked_of_the_field():
    """Rays are addressed by normalised pixel coordinates: the same viewing direction of a
    half-size image (K scaled with it) gets the same (u, v) code."""
    from bevlab.geometry import normalise_pixels, project

    K = intrinsics_from_hfov(70.0, 64, 32)
    K2 = scale_intrinsics(K, 0.5, 0.5)
    p = torch.tensor([[2.0, 0.5, 10.0], [-3.0, 1.0, 20.0]])
    uv1, _ = project(p, K)
    uv2, _ = project(p, K2)
    torch.testing.assert_close(normalise_pixels(uv1, 32, 64), normalise_pixels(uv2, 16, 32))
