"""Colours of class ids and BEV label images, the one palette of the world's preview, the
training visualiser and the report's figures."""

from __future__ import annotations

import numpy as np
import torch
from PIL import Image


def class_colours(n: int) -> np.ndarray:
    """(n + 1, 3) uint8 distinct colours; the last row (ignore) is black."""
    rng = np.random.RandomState(7)
    cols = (rng.rand(n, 3) * 200 + 40).astype(np.uint8)
    return np.concatenate([cols, np.zeros((1, 3), np.uint8)])


def colour_ids(ids: np.ndarray, n: int) -> np.ndarray:
    pal = class_colours(n)
    return pal[np.where(ids >= n, n, ids)]


def bev_image(
    bev: torch.Tensor, valid: torch.Tensor, n: int, multilabel: bool, size: int
) -> np.ndarray:
    """RGB (size, size, 3) of a BEV label, forward up."""
    if multilabel:  # show the last set class (objects are drawn over layout)
        idx = torch.arange(1, n + 1)[:, None, None]
        ids = (bev.long() * idx).max(0).values - 1
        ids = torch.where(ids < 0, torch.full_like(ids, n), ids)
    else:
        ids = bev.long()
    img = colour_ids(ids.numpy(), n) * valid.numpy()[..., None]
    return np.array(Image.fromarray(img[::-1].astype(np.uint8)).resize((size, size), Image.NEAREST))
