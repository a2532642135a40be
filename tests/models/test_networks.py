"""The model zoo behind one interface: every model config builds, maps (image, K,
T_bev_cam) to logits on the grid, and trains every part; backbones and weight files."""

from pathlib import Path

import pytest
import timm
import torch
from hydra import compose, initialize_config_dir

from bevlab.config import register_resolvers
from bevlab.data.label_space import LabelSpace
from bevlab.geometry import CameraMount, intrinsics_from_hfov
from bevlab.jobs.build import build_model
from bevlab.models.backbones import ImageEncoder

CONF = str(Path(__file__).resolve().parents[2] / "src" / "bevlab" / "conf")
MODELS = ["simple_bev", "skyeye", "lss"]
register_resolvers()


def _model(name, *overrides):
    with initialize_config_dir(version_base="1.3", config_dir=CONF):
        cfg = compose("train", overrides=[f"model={name}", "profile=smoke", *overrides])
    space = LabelSpace.of(cfg.dataset)
    return build_model(cfg.model, space), space.grid


@pytest.mark.parametrize("name", MODELS)
def test_model_maps_image_to_grid_and_trains_every_part(name):
    torch.manual_seed(0)
    m, grid = _model(name)
    H, W = 48, 96
    K = intrinsics_from_hfov(70.0, W, H).expand(2, 3, 3)
    T = CameraMount(height=1.5, pitch=-3.0).T_bev_cam().expand(2, 4, 4)
    out = m(torch.rand(2, 3, H, W), K, T)
    assert out.shape == (2, 14, *grid.shape)  # the nuScenes-like world's 14 classes
    out.square().mean().backward()
    assert not [n for n, p in m.named_parameters() if p.grad is None]
    # residual branches start at zero (zero-init last BN), so judge each part as a whole
    moved = {n.split(".")[0] for n, p in m.named_parameters() if p.grad.abs().sum() > 0}
    parts = {n.split(".")[0] for n, _ in m.named_parameters()}
    assert moved == parts and {"encoder", "decoder", "head"} <= parts
    assert ("view_transformer" in parts) == (name != "simple_bev")  # Simple-BEV's has none


@pytest.mark.parametrize("name", MODELS)
def test_every_part_is_replaceable_by_config(name):
    m, _ = _model(
        name,
        "model.encoder.backbone=efficientnet_b0",
        "model.encoder.out_indices=[2,3]",
        "+model.head.hidden=4",
    )
    assert m.encoder.stride == 8 and m.head[0].out_channels == 4


@pytest.mark.parametrize(
    "backbone",
    ["resnet18", "resnet50", "resnet101"] + [f"efficientnet_b{i}" for i in range(5)],
)
@pytest.mark.parametrize("merge", ["sum", "concat"])
def test_backbones_merge_levels_at_the_finest_stride(backbone, merge):
    enc = ImageEncoder(backbone, out_indices=(2, 3, 4), out_channels=8, merge=merge).eval()
    with torch.no_grad():
        out = enc(torch.rand(1, 3, 64, 96))
    assert enc.stride == 8 and out.shape == (1, 8, 8, 12)


def test_output_stride_is_timms_dilation():
    enc = ImageEncoder("resnet18", out_indices=(2, 3, 4), output_stride=8)
    assert enc.net.feature_info.reduction() == [8, 8, 8]


def test_local_weights_file_is_loaded_and_checked(tmp_path):
    src = timm.create_model("resnet18", features_only=True, out_indices=(1, 2))
    torch.save(src.state_dict(), tmp_path / "r18.pt")
    enc = ImageEncoder("resnet18", out_indices=(1, 2), weights=str(tmp_path / "r18.pt"))
    for (n, a), b in zip(src.state_dict().items(), enc.net.state_dict().values()):
        assert torch.equal(a, b), n
    partial = {k: v for k, v in src.state_dict().items() if not k.startswith("layer2")}
    torch.save(partial, tmp_path / "partial.pt")
    with pytest.raises(ValueError, match=r"partial.pt: backbone weights miss \d+ keys"):
        ImageEncoder("resnet18", out_indices=(1, 2), weights=str(tmp_path / "partial.pt"))
    with pytest.raises(FileNotFoundError, match="model.encoder.weights"):
        ImageEncoder("resnet18", weights=str(tmp_path / "none.pt"))


def test_unknown_backbone_names_the_key():
    with pytest.raises(ValueError, match="model.encoder.backbone: 'resnet19'"):
        ImageEncoder("resnet19")


def _map_and_backward(m, grid):
    """Map two images to ``grid`` (the nuScenes-like world's 14 classes) and backpropagate."""
    K = intrinsics_from_hfov(70.0, 96, 48).expand(2, 3, 3)
    T = CameraMount(height=1.5).T_bev_cam().expand(2, 4, 4)
    out = m(torch.rand(2, 3, 48, 96), K, T)
    assert out.shape == (2, 14, *grid.shape)
    out.square().mean().backward()


@pytest.mark.parametrize(
    "candidate, layers",
    [
        ("c1x1", [(1, 1)]),
        ("c1x1_c3x3", [(1, 1), (3, 3)]),
        ("c1x1_sum_ch32", [(1, 1)]),
    ],
)
def test_candidate_quick_networks_change_only_what_they_name(candidate, layers):
    """conf/net's candidates (issue 38): the compression's kernels, and for the Fast-BEV-like
    one an FPN sum merge at 32 image channels; each maps an image to the grid and trains."""
    ref, grid = _model("simple_bev")
    m, _ = _model("simple_bev", f"+net={candidate}")
    convs = [c for c in m.decoder.compress if isinstance(c, torch.nn.Conv2d)]
    assert [c.kernel_size for c in convs] == layers
    assert [c.kernel_size for c in ref.decoder.compress if isinstance(c, torch.nn.Conv2d)] == [
        (3, 3)
    ]
    assert m.encoder.merge == ("sum" if candidate.endswith("ch32") else "concat")
    assert m.encoder.out_channels == (32 if candidate.endswith("ch32") else 16)
    _map_and_backward(m, grid)
    assert all(c.weight.grad.abs().sum() > 0 for c in convs)


@pytest.mark.parametrize(
    "candidate, z_bins, refine", [("skyeye_refine1", 8, 1), ("skyeye_z4", 4, 2)]
)
def test_candidate_quick_skyeyes_change_only_what_they_name(candidate, z_bins, refine):
    """conf/net's SkyEye candidates (issue 38): the voxel grid's height bins and the number
    of 3x3x3 refinement convolutions; each maps an image to the grid and trains."""
    ref, grid = _model("skyeye")
    m, _ = _model("skyeye", f"+net={candidate}")
    assert (ref.view_transformer.z_bins, len(ref.view_transformer.refine)) == (8, 2)
    assert (m.view_transformer.z_bins, len(m.view_transformer.refine)) == (z_bins, refine)
    assert len(m.view_transformer.voxels) * 8 == len(ref.view_transformer.voxels) * z_bins
    _map_and_backward(m, grid)
    assert all(p.grad.abs().sum() > 0 for p in m.view_transformer.refine.parameters())


def test_unknown_compression_names_the_key():
    with pytest.raises(ValueError, match="model.decoder.compress"):
        _model("simple_bev", "model.decoder.compress=conv5x5")
