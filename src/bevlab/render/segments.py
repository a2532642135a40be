"""Object-aware depth rendering (beyond the thesis): where an object's footprint lies
behind the surface a target pixel sees.

A pixel that sees an object sees a vertical face: its depth point lies on the footprint's
outline, so about half of those points sample the cell in front of the object, and
symmetric depth noise puts the outward half in front of it. The footprint lies *behind*
the visible face, over about the object's depth extent. ``ObjectSegments`` tells the
depth renderer, for each target pixel whose PV target is an object class, how far behind
its surface point to look: ``samples`` points at the midpoints of equal parts of the
segment [0, extent] metres behind it, horizontally away from the camera along the ray's
ground direction (``samples=1``: one point half the extent
behind the surface, a class-conditional push), reduced to one value a class by their
``mean`` or ``max`` (the footprint contains at least one point of the segment). Pixels of
layout classes (the ground is where its depth says) keep their surface point.
"""

from __future__ import annotations

import torch
from torch import nn

from bevlab.config import check_integer

REDUCTIONS = ("mean", "max")


class ObjectSegments(nn.Module):
    """Per-class segment lengths behind the surface of object pixels.

    Args:
        extent_m: class name -> depth extent (metres) of the segment behind a pixel
            labelled with that class; classes not named get none (their surface point).
        class_names: the dataset's classes (the PV targets' channel / id order).
        samples: points on each segment.
        reduce: ``mean`` or ``max`` of the points' values, per class.
    """

    def __init__(
        self,
        extent_m: dict[str, float],
        class_names: list[str],
        samples: int = 4,
        reduce: str = "mean",
    ):
        super().__init__()
        unknown = sorted(set(extent_m) - set(class_names))
        if unknown:
            raise ValueError(
                f"renderer.segments.extent_m: {unknown} are not classes of this dataset "
                f"({list(class_names)})"
            )
        if any(float(v) < 0 for v in extent_m.values()):
            raise ValueError(f"renderer.segments.extent_m: expected metres >= 0, got {extent_m}")
        check_integer("renderer.segments.samples", samples, 1)
        if reduce not in REDUCTIONS:
            raise ValueError(
                f"renderer.segments.reduce: expected one of {REDUCTIONS}, got '{reduce}'"
            )
        self.samples, self.reduce = samples, reduce
        # (C + 1,) metres: one a class, then 0 for ids beyond the classes (255 ignore)
        extent = [float(extent_m.get(c, 0.0)) for c in class_names] + [0.0]
        self.extent: torch.Tensor
        self.register_buffer("extent", torch.tensor(extent), persistent=False)
        self.objects = [(c, e) for c, e in enumerate(extent[:-1]) if e > 0]

    def pixel_extent(
        self, semantics: torch.Tensor, multilabel: bool, index: torch.Tensor
    ) -> torch.Tensor:
        """Segment length (metres) of the target pixels at ``index`` (M,) (flat into
        (B, S, H, W)), (M,): of the pixel's class (multiclass ids (B, S, H, W)), or the
        longest of its classes (multilabel (B, S, C, H, W) bool); 0 for layout classes
        and ignored pixels."""
        ext = self.extent.to(semantics.device)
        if not multilabel:
            return ext[semantics.reshape(-1)[index].long().clamp(max=len(ext) - 1)]
        B, S, C, H, W = semantics.shape
        flat = semantics.reshape(-1)
        # the flat position of each pixel's class-0 element in (B, S, C, H, W)
        base = index + (index // (H * W)) * ((C - 1) * H * W)
        out = torch.zeros(index.shape, device=semantics.device)
        for c, e in self.objects:
            out = torch.where(flat[base + c * H * W], out.clamp(min=e), out)
        return out

    def fractions(self, device=None, dtype=torch.float32) -> torch.Tensor:
        """(samples,) where the points lie on a segment, as fractions of its length."""
        k = torch.arange(self.samples, device=device, dtype=dtype)
        return (k + 0.5) / self.samples

    def combine(self, values: torch.Tensor, inside: torch.Tensor) -> torch.Tensor:
        """values (C, M, samples) of the points, inside (M, samples) bool: on the grid
        -> (C, M), over the points inside (each segment has at least one)."""
        w = inside[None].to(values.dtype)
        if self.reduce == "mean":
            return (values * w).sum(-1) / w.sum(-1)
        return values.masked_fill(~inside[None], float("-inf")).amax(-1)
