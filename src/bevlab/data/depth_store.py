"""Precomputed z-depth of a dataset, one file per frame, described by its ``meta.json``.

A depth folder (e.g. ``<nuScenes root>/bevlab/depth/metric3d_giant2/``) holds
``<frame key>.png`` or ``<frame key>.npy`` and a ``meta.json`` that says how to read them;
the reader never guesses from the files (docs/formats.md, "Metric3D v2 depth"):

- ``{"format": "png_uint16", "scale": s}``: 16-bit PNG, metres = value / s (Metric3D's
  demo writes s = 200, KITTI-style files s = 256); 0 = no depth;
- ``{"format": "npy_float16"}``: float16 ``.npy`` in metres (lossless for Metric3D's
  output); 0, negative or non-finite = no depth.

Other keys (``model``, ``checkpoint``, ...) are kept as provenance.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from bevlab.formats.encodings import read_png
from bevlab.formats.files import atomic_write_bytes

FORMATS = ("png_uint16", "npy_float16")


class DepthStore:
    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        meta_path = self.folder / "meta.json"
        try:
            self.meta = json.loads(meta_path.read_text())
        except FileNotFoundError:
            raise FileNotFoundError(
                f"{meta_path}: missing; a depth folder says how its files are stored, e.g. "
                f'{{"format": "png_uint16", "scale": 256}} or {{"format": "npy_float16"}}'
            ) from None
        except ValueError as e:
            raise ValueError(f"{meta_path}: not JSON ({e})") from None
        self.format = self.meta.get("format")
        if self.format not in FORMATS:
            raise ValueError(
                f"{meta_path}: 'format' is {self.format!r}; expected one of {list(FORMATS)}"
            )
        self.scale = None
        if self.format == "png_uint16":
            try:
                self.scale = float(self.meta["scale"])
            except (KeyError, TypeError, ValueError):
                raise ValueError(
                    f"{meta_path}: format png_uint16 needs 'scale' (stored value per metre), "
                    f"got {self.meta.get('scale')!r}"
                ) from None
            if not self.scale > 0:
                raise ValueError(f"{meta_path}: 'scale' must be > 0, got {self.scale}")
        self.suffix = ".png" if self.format == "png_uint16" else ".npy"

    def path(self, key: str) -> Path:
        return self.folder / f"{key}{self.suffix}"

    def read(self, key: str, size: tuple[int, int] | None = None) -> torch.Tensor:
        """z-depth (H, W) float32 metres of frame ``key`` (0 = none), resized (nearest) to
        ``size`` = (W, H) when given."""
        path = self.path(key)
        if self.format == "png_uint16":
            raw = read_png(path)
            if raw.dtype != np.uint16:
                raise ValueError(
                    f"{path}: expected a 16-bit PNG (meta.json: png_uint16), got {raw.dtype}"
                )
            depth = raw.astype(np.float32) / self.scale
        else:
            try:
                raw = np.load(path)
            except FileNotFoundError:
                raise FileNotFoundError(f"{path}: file is missing") from None
            except ValueError as e:
                raise ValueError(f"{path}: unreadable .npy ({e})") from None
            if raw.dtype != np.float16 or raw.ndim != 2:
                raise ValueError(
                    f"{path}: expected a 2-D float16 array (meta.json: npy_float16), got "
                    f"{raw.dtype} {raw.shape}"
                )
            depth = raw.astype(np.float32)
            depth[~np.isfinite(depth) | (depth < 0)] = 0.0
        if size is not None and (depth.shape[1], depth.shape[0]) != tuple(size):
            depth = np.array(Image.fromarray(depth, mode="F").resize(size, Image.NEAREST))
        return torch.from_numpy(depth)

    def write(self, key: str, depth: np.ndarray) -> Path:
        """Store z-depth (H, W) metres of frame ``key`` in this folder's format."""
        path = self.path(key)
        buf = io.BytesIO()
        if self.format == "png_uint16":
            v = np.clip(np.round(np.nan_to_num(depth) * self.scale), 0, 65535).astype(np.uint16)
            Image.fromarray(v).save(buf, format="PNG")
        else:
            np.save(buf, np.nan_to_num(depth).astype(np.float16))
        atomic_write_bytes(path, buf.getvalue())  # an interrupted run leaves no half file
        return path

    @staticmethod
    def create(
        folder: str | Path, fmt: str, scale: float | None = None, **provenance
    ) -> DepthStore:
        """A new depth folder with its ``meta.json``."""
        if fmt not in FORMATS:
            raise ValueError(f"depth format: expected one of {list(FORMATS)}, got {fmt!r}")
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        meta = {"format": fmt, **({"scale": scale} if fmt == "png_uint16" else {}), **provenance}
        (folder / "meta.json").write_text(json.dumps(meta, indent=1))
        return DepthStore(folder)
