"""Monocular metric depth of every frame of a dataset with Metric3D v2, stored for RendBEV.

Conventions (docs/formats.md, "Metric3D v2 depth"): the ViT models take 616 x 1064 inputs: the
image is resized keeping its aspect ratio (K scaled with it) and padded with the mean
colour; the network predicts depth for a canonical focal length of 1000 px, so metric
z-depth = prediction x fx_scaled / 1000, clamped to [0, 300] m, then cropped back and
resized to the image. The model comes from a local clone of YvanYin/Metric3D through
``torch.hub`` (``source='local'``, no network) and a local checkpoint; since Metric3D's
builders load weights with ``strict=False``, the checkpoint's missing keys are checked
here and refused.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

INPUT_HW = (616, 1064)
MEAN = torch.tensor([123.675, 116.28, 103.53]).view(3, 1, 1)
STD = torch.tensor([58.395, 57.12, 57.375]).view(3, 1, 1)
CANONICAL_FOCAL = 1000.0
MAX_DEPTH = 300.0


def load_metric3d(hub_dir: str | Path, model: str, checkpoint: str | Path) -> torch.nn.Module:
    """Metric3D v2 ``model`` (e.g. ``metric3d_vit_small``) from a local clone ``hub_dir``
    and the weights of ``checkpoint``; every weight of the model must be in it."""
    hub_dir, checkpoint = Path(hub_dir), Path(checkpoint)
    if not (hub_dir / "hubconf.py").is_file():
        raise FileNotFoundError(
            f"--hub {hub_dir}: no hubconf.py (expected a local clone of "
            f"https://github.com/YvanYin/Metric3D; git clone it on a machine with network access)"
        )
    if not checkpoint.is_file():
        raise FileNotFoundError(
            f"--checkpoint {checkpoint}: missing (download e.g. metric_depth_vit_small_800k.pth "
            f"from the Metric3D model zoo)"
        )
    net = torch.hub.load(str(hub_dir), model, source="local", pretrain=False)
    state = torch.load(checkpoint, map_location="cpu", weights_only=True)
    state = state.get("model_state_dict", state)
    missing, unexpected = net.load_state_dict(state, strict=False)
    if missing:
        raise ValueError(
            f"{checkpoint}: {len(missing)} weights of {model} are not in the checkpoint "
            f"(e.g. {missing[:5]}); Metric3D would load it silently with random weights"
        )
    return net.eval()


def predict_depth(net: torch.nn.Module, rgb: np.ndarray, fx: float) -> np.ndarray:
    """Metric z-depth (H, W) float32 metres of an RGB uint8 image (H, W, 3) whose focal
    length is ``fx`` pixels, by Metric3D's canonical-camera protocol."""
    H, W = rgb.shape[:2]
    s = min(INPUT_HW[0] / H, INPUT_HW[1] / W)
    h, w = round(H * s), round(W * s)
    x = torch.from_numpy(rgb).permute(2, 0, 1).float()[None]
    x = F.interpolate(x, size=(h, w), mode="bilinear", align_corners=False)[0]
    top, left = (INPUT_HW[0] - h) // 2, (INPUT_HW[1] - w) // 2
    padded = MEAN.expand(3, *INPUT_HW).clone()
    padded[:, top : top + h, left : left + w] = x
    with torch.no_grad():
        pred = net.inference({"input": ((padded - MEAN) / STD)[None]})[0]
    pred = pred.reshape(1, 1, *pred.shape[-2:])[..., top : top + h, left : left + w]
    depth = pred * (fx * s / CANONICAL_FOCAL)
    depth = F.interpolate(depth, size=(H, W), mode="bilinear", align_corners=False)
    return depth[0, 0].clamp(0, MAX_DEPTH).numpy().astype(np.float32)
