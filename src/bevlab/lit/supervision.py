"""RenderingSupervision: what RendBEV compares, shared by the task's training step, the
class-weight estimate and the audit (which renders truth or free logits, no network).

A BEV (B, C, Hb, Wb) is rendered into the batch's target views by the renderer (depth or
volumetric; object-aware with ``renderer.segments``) and paired with the PV targets of the
same pixels; motion masking (``+motion=mask``, ``mask_moved``) drops the dynamic classes of
non-reference frames there. A BEV flow (``+motion=flow``) comes from the network and is
passed in.
"""

from __future__ import annotations

import torch
from torch import nn

from bevlab.data.batch import Batch
from bevlab.losses.motion import mask_dynamic
from bevlab.render.pixels import RenderedPixels


class RenderingSupervision(nn.Module):
    """``renderer`` (an ``nn.Module`` of ``bevlab.render``) with the label kind and the
    motion masking: ``dynamic_classes`` (C,) bool supervised on the reference frame only,
    or with ``moved_m`` only where the object seen moved more than ``moved_m`` metres
    between the reference and the target time (the batch's ``tgt_speed``)."""

    def __init__(
        self,
        renderer: nn.Module,
        *,
        multilabel: bool,
        dynamic_classes: torch.Tensor | None = None,
        moved_m: float | None = None,
    ):
        super().__init__()
        self.renderer, self.multilabel = renderer, multilabel
        self.dynamic_classes, self.moved_m = dynamic_classes, moved_m

    @property
    def ray_stride(self) -> int:
        """The renderer renders every s-th pixel of every s-th row of the targets."""
        return getattr(self.renderer, "ray_stride", 1)

    @property
    def object_aware(self) -> bool:
        """The renderer reads the PV targets (object-aware rendering, ``render.segments``)."""
        return getattr(self.renderer, "segments", None) is not None

    @property
    def output(self) -> str:
        """What the renderer's values are: ``logits`` or ``probabilities``."""
        return getattr(self.renderer, "output", "logits")

    def render(
        self, batch: Batch, bev: torch.Tensor, flow: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``bev`` (B, C, Hb, Wb) rendered into the batch's target views: (B, S, C, H', W')
        and valid (B, S, H', W'), with every input the renderer reads from the batch (the
        world's occupancy, the target images, the PV targets) and the BEV flow."""
        extra: dict[str, torch.Tensor] = {}
        if "occupancy" in batch:
            extra["occupancy"] = batch["occupancy"]
        if "tgt_image" in batch:
            extra["tgt_image"] = batch["tgt_image"]
        if flow is not None:
            extra.update(flow=flow, tgt_dt=batch["tgt_dt"])
        if self.object_aware:
            extra["tgt_semantics"] = batch["tgt_semantics"]
        return self.renderer(
            bev, batch["tgt_depth"], batch["tgt_K"], batch["T_ref_tgt"], batch["T_bev_cam"], **extra
        )

    def render_pixels(
        self, batch: Batch, bev: torch.Tensor, flow: torch.Tensor | None = None
    ) -> RenderedPixels:
        """What ``render`` gives, at the valid pixels only: the depth renderer samples
        nothing else (``DepthRenderer.render_pixels``), another renderer's dense output
        is packed."""
        render_pixels = getattr(self.renderer, "render_pixels", None)
        if render_pixels is None:
            return RenderedPixels.from_dense(*self.render(batch, bev, flow))
        extra = {"flow": flow, "tgt_dt": batch["tgt_dt"]} if flow is not None else {}
        if self.object_aware:
            extra["tgt_semantics"] = batch["tgt_semantics"]
        return render_pixels(
            bev, batch["tgt_depth"], batch["tgt_K"], batch["T_ref_tgt"], batch["T_bev_cam"], **extra
        )

    def supervised_pixels(
        self, batch: Batch, bev: torch.Tensor, flow: torch.Tensor | None = None
    ) -> tuple[RenderedPixels, torch.Tensor, torch.Tensor]:
        """What the rendering loss compares: ``bev`` rendered at the valid target pixels
        (``render_pixels``: values (C, M)), their PV targets (1, C, M) bool or (1, M) ids
        and the loss's valid mask (1, M), or (1, C, M) where motion masking drops dynamic
        classes of non-reference frames (with ``moved_m``, only at pixels of objects that
        moved). The losses read the M pixels as one batch."""
        px = self.render_pixels(batch, bev, flow)
        s = self.ray_stride
        target = px.take(batch["tgt_semantics"][..., ::s, ::s])[None]
        valid = px.take(batch["tgt_valid"][..., ::s, ::s])[None]
        if self.dynamic_classes is not None:
            kept = batch["tgt_is_ref"].flatten()[px.frame]
            if self.moved_m is not None:  # and where the object seen did not move
                dt = batch["tgt_dt"].abs().flatten()[px.frame]
                kept = kept | (px.take(batch["tgt_speed"][..., ::s, ::s]) * dt <= self.moved_m)
            valid = mask_dynamic(
                target, valid, kept[None], self.dynamic_classes.to(valid.device), self.multilabel
            )
        return px, target, valid
