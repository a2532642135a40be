"""What the rendering loss reaches: the target pixels it uses and the BEV cells it observes."""

from __future__ import annotations

import torch

from bevlab.audit.agreement import class_mask, id_onehot, target_classes
from bevlab.lit.supervision import RenderingSupervision


def labelled_pixels(
    tgt_semantics: torch.Tensor, tgt_valid: torch.Tensor, multilabel: bool, num_classes: int
) -> torch.Tensor:
    """Valid target pixels per class (C,) of targets (B, S, C, H, W) bool or (B, S, H, W)
    ids, under tgt_valid (B, S, H, W)."""
    if multilabel:
        return (tgt_semantics & tgt_valid[:, :, None]).sum((0, 1, 3, 4)).double()
    ids = tgt_semantics[tgt_valid & (tgt_semantics < num_classes)]
    return torch.bincount(ids.flatten(), minlength=num_classes).double()


def used_pixels(
    target: torch.Tensor, valid: torch.Tensor, multilabel: bool, num_classes: int
) -> torch.Tensor:
    """Pixels per class (C,) that enter the loss: rendered (in the grid, with geometry) and
    valid for the loss; target (1, C, M) / (1, M), valid (1, M) / (1, C, M)."""
    t = target_classes(target, multilabel, num_classes)
    return (t & class_mask(valid, num_classes)).sum(1).double()


def observed_cells(
    supervision: RenderingSupervision, batch: dict, shape: tuple[int, int, int, int]
) -> torch.Tensor:
    """(B, C, Hb, Wb) bool: the BEV cells of each class that some loss pixel of the batch
    samples (non-zero gradient of the rendered values under the loss's valid mask), with
    the job's renderer and motion masking (``RenderingSupervision.supervised_pixels``)."""
    ref = batch["image"]
    bev = torch.zeros(shape, device=ref.device, dtype=ref.dtype, requires_grad=True)
    with torch.enable_grad():
        px, _, valid = supervision.supervised_pixels(batch, bev)
        mask = class_mask(valid, shape[1]).to(px.values.dtype)
        (px.values * mask).sum().backward()
    return bev.grad != 0


def true_cells(bev_target: torch.Tensor, bev_valid: torch.Tensor, multilabel: bool, C: int):
    """(B, C, Hb, Wb) bool: the valid cells of each class in BEV labels (B, C, Hb, Wb) bool
    or (B, Hb, Wb) ids."""
    t = bev_target.bool() if multilabel else id_onehot(bev_target, C, 1)
    return t & bev_valid[:, None].bool()
