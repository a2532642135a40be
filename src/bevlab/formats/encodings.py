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

import errno
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import torch
from PIL import Image

DEPTH_SCALE = 256.0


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


class DiskFullError(OSError):
    """No space left for a file: one line naming its folder, the space it needs and the
    space free there."""

    def __init__(self, path: Path, needed_bytes: int):
        path = Path(path)
        try:
            free = f"{shutil.disk_usage(path.parent).free / 2**20:.1f} MiB free"
        except OSError:
            free = "free space unknown"
        super().__init__(
            errno.ENOSPC,
            f"{path.parent}: no space left on the device for {path.name} (needs about "
            f"{needed_bytes / 2**20:.1f} MiB, {free}); free space there or point "
            f"paths.output_dir elsewhere, then rerun the same command",
        )

    def __str__(self) -> str:
        return self.strerror


def process_umask() -> int:
    """This process' umask, read without changing it (Linux' /proc; else set and reset)."""
    try:
        with open("/proc/self/status") as f:
            return next(int(line.split()[1], 8) for line in f if line.startswith("Umask:"))
    except (OSError, StopIteration):
        mask = os.umask(0o022)
        os.umask(mask)
        return mask


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write to a temporary file beside ``path`` and rename: readers see all or nothing.
    The file gets the mode of any file this process creates (0666 less the umask;
    ``mkstemp``'s own 0600 would hide it from a cluster's other users). A failed write
    leaves nothing behind; a full disk is a ``DiskFullError``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~process_umask())
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(e, OSError) and e.errno == errno.ENOSPC:
            raise DiskFullError(path, len(data)) from None
        raise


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
