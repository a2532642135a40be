"""Moving objects in RendBEV (beyond the thesis, Section 3.4.4's limitation): supervision
masks and the BEV-flow prior.

RendBEV renders the reference frame's BEV into other frames as if the scene were static;
an object that moved between t and t' is then supervised at the wrong place (its class
where it is at t', "not it" where it was at t), which blurs objects along their motion.
``mask_dynamic``: classes that move are supervised only on target frames that are the
reference frame itself (t' = t), static classes on every target frame. The other
strategy predicts a BEV flow that the renderer follows (``DepthRenderer(flow=...)``);
``flow_smoothness`` is its optional prior, and ``dynamic_probability`` its optional gate:
the flow times the predicted probability that a cell holds a class that moves, so that
it is zero on the ground and on buildings (an ungated flow can lower the rendering loss
by moving samples of the ground as well as of objects).
"""

from __future__ import annotations

import torch


def dynamic_class_mask(class_names: list[str], dynamic: list[str]) -> torch.Tensor:
    """(C,) bool: which of ``class_names`` are in ``dynamic``; at least one must be."""
    mask = torch.tensor([c in dynamic for c in class_names])
    if not mask.any():
        raise ValueError(
            f"motion.dynamic_classes: none of {list(dynamic)} is a class of this dataset "
            f"({class_names})"
        )
    return mask


def mask_dynamic(
    target: torch.Tensor,
    valid: torch.Tensor,
    is_ref: torch.Tensor,
    dynamic: torch.Tensor,
    multilabel: bool,
) -> torch.Tensor:
    """The valid mask of rendered PV supervision with dynamic classes kept on the reference
    frame only.

    target: (N, C, *P) bool (multilabel) or (N, *P) long ids (255 ignore), for pixels P
    ((H, W) of N images, or (M,) rendered pixels with N = 1: ``RenderedPixels``); valid
    (N, *P) bool; is_ref bool broadcastable to valid: whether a pixel's target is the
    reference frame ((N, 1, 1) per image, or (N, M) per pixel; or any pixel whose dynamic
    classes are kept, e.g. one that sees an object that did not move); dynamic (C,) bool.
    Returns, multilabel, a per-class mask (N, C, *P): dynamic channels invalid on
    non-reference frames; multiclass, a pixel mask (N, *P): pixels labelled with a dynamic
    class invalid on non-reference frames (classes compete in one softmax, so a channel
    cannot be left out alone).
    """
    if multilabel:
        keep = is_ref.unsqueeze(1) | ~dynamic.view(1, -1, *([1] * (valid.dim() - 1)))
        return valid.unsqueeze(1) & keep
    C = dynamic.shape[0]
    labelled_dynamic = dynamic[target.clamp(max=C - 1)] & (target < C)
    return valid & (is_ref | ~labelled_dynamic)


def flow_smoothness(flow: torch.Tensor) -> torch.Tensor:
    """Mean absolute difference of BEV flow (B, 2, Hb, Wb) between neighbouring cells
    (total variation, m/s per cell): objects move as a whole, the ground does not move."""
    dx = (flow[:, :, 1:] - flow[:, :, :-1]).abs().mean()
    dy = (flow[:, :, :, 1:] - flow[:, :, :, :-1]).abs().mean()
    return dx + dy


def dynamic_probability(bev: torch.Tensor, dynamic: torch.Tensor, multilabel: bool) -> torch.Tensor:
    """The predicted probability (B, 1, Hb, Wb) that a cell holds a dynamic class, from
    BEV logits (B, C, Hb, Wb) and dynamic (C,) bool: the largest sigmoid of the dynamic
    classes (multilabel), or the softmax mass on them (multiclass)."""
    d = dynamic.to(bev.device)
    if multilabel:
        return bev[:, d].sigmoid().amax(1, keepdim=True)
    return bev.softmax(1)[:, d].sum(1, keepdim=True)
