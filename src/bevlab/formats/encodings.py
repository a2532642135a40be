"""On-disk encodings shared by every dataset (see DESIGN.md, "Labels").

* Multilabel BEV labels: C boolean masks bit-packed into one 16-bit grayscale PNG,
  bit c for class c and bit C meaning *invalid* (the PON encoding; C <= 15).
* Multiclass labels: uint8 ids, 255 = ignore.
* Depth: uint16 PNG of z-depth * scale (bevlab writes scale 256, KITTI-style; 0 = no
  depth); the scale is stated in each dataset's metadata, never guessed.
* Voxel occupancy: (Z, Hb, Wb) bool bit-packed into one 16-bit PNG (bit z for height
  bin z, Z <= 16).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from bevlab.formats.files import atomic_write_bytes

DEPTH_SCALE = 256.0
SPEED_SCALE = 10.0  # speed PNG units per m/s (8-bit: 0 .. 25.5 m/s in 0.1 m/s steps)


def encode_multilabel(labels: torch.Tensor, valid: torch.Tensor) -> np.ndarray:
    """(C, H, W) bool + (H, W) bool valid -> (H, W) uint16 with bit C = invalid."""
    C = labels.shape[0]
    if C > 15:
        raise ValueError(f"the PON encoding holds at most 15 classes, got {C}")
    weights = (2 ** torch.arange(C, dtype=torch.int32))[:, None, None]
    packed = (labels.to(torch.int32) * weights).sum(0) + (~valid).to(torch.int32) * (2**C)
    return packed.numpy().astype(np.uint16)


def decode_multilabel(packed: np.ndarray, num_classes: int, path: str | os.PathLike = "<array>"):
    """(H, W) uint16 -> labels (C, H, W) bool and valid (H, W) bool.

    Raises ValueError naming ``path`` if bits beyond the invalid bit are set.
    """
    p = torch.from_numpy(packed.astype(np.int32))
    if (p >> (num_classes + 1)).any():
        raise ValueError(
            f"{path}: label bits beyond the {num_classes} classes and the invalid bit are set"
        )
    bits = (p[None] >> torch.arange(num_classes + 1)[:, None, None]) & 1
    return bits[:num_classes].bool(), ~bits[num_classes].bool()


def encode_speed(speed: torch.Tensor) -> np.ndarray:
    """(H, W) float m/s >= 0 -> (H, W) uint8 in 1 / SPEED_SCALE m/s, clipped at 25.5 m/s."""
    return (speed * SPEED_SCALE).round().clamp(0, 255).to(torch.uint8).numpy()


def decode_speed(array: np.ndarray, scale: float = SPEED_SCALE) -> torch.Tensor:
    """(H, W) uint8 -> (H, W) float32 m/s."""
    return torch.from_numpy(array.astype(np.float32)) / scale


def encode_occupancy(occ: torch.Tensor):
    """(Z, Hb, Wb) bool -> (Hb, Wb) uint16, bit z set where voxel z is occupied."""
    bits = (
        occ.to(torch.int32) << torch.arange(occ.shape[0], dtype=torch.int32)[:, None, None]
    ).sum(0)
    return bits.numpy().astype(np.uint16)


def decode_occupancy(packed, z: int) -> torch.Tensor:
    """(Hb, Wb) uint16 -> (Z, Hb, Wb) bool."""
    p = torch.from_numpy(packed.astype(np.int32))
    return ((p[None] >> torch.arange(z)[:, None, None]) & 1).bool()


def encode_depth(depth: torch.Tensor, scale: float = DEPTH_SCALE) -> np.ndarray:
    """(H, W) metres -> uint16 (0 = no depth); values clipped to the uint16 range."""
    return (depth * scale + 0.5).clamp(0, 65535).to(torch.int32).numpy().astype(np.uint16)


def decode_depth(raw: np.ndarray, scale: float) -> torch.Tensor:
    """uint16 (H, W) -> metres float32 (0 = no depth)."""
    return torch.from_numpy(raw.astype(np.float32) / scale)


def write_png(path: Path, array: np.ndarray) -> None:
    """Write uint8 (H, W[, 3]) or uint16 (H, W) PNG atomically (deterministic bytes)."""
    import io

    buf = io.BytesIO()
    Image.fromarray(array).save(buf, format="PNG", optimize=False, compress_level=6)
    atomic_write_bytes(path, buf.getvalue())


def read_rgb(path: Path, size: tuple[int, int] | None = None) -> np.ndarray:
    """An image file as RGB uint8 (H, W, 3), resized (bilinear) to ``size`` = (W, H) when
    given; a clear error names a missing, unreadable or truncated file."""
    try:
        with Image.open(path) as im:
            im = im.convert("RGB")
            return np.array(im.resize(size, Image.BILINEAR) if size else im)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: file is missing") from None
    except OSError as e:
        raise OSError(f"{path}: unreadable or truncated image ({e})") from None


def read_png(path: Path) -> np.ndarray:
    """Read a PNG as a numpy array; a clear error names an unreadable or truncated file."""
    try:
        with Image.open(path) as im:
            im.load()
            return np.array(im)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: file is missing") from None
    except (OSError, SyntaxError, ValueError) as e:
        raise OSError(f"{path}: unreadable or truncated image ({e})") from None
