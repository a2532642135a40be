"""BEVTask: one LightningModule for RendBEV pretraining, supervised training and fine-tuning.

Modes: ``rendbev`` (the BEV output is rendered into target views and supervised with PV
targets; a batch that carries BEV labels is refused), ``supervised`` (BEV labels from
scratch), ``finetune`` (supervised, initialised from ``init_ckpt``). Losses are named,
weighted terms; validation accumulates masked IoU over the whole split.
"""

from __future__ import annotations

import logging
import time

import lightning as L
import torch
from torch import nn
from torch._dynamo.exc import BackendCompilerFailed

from bevlab.data.collate import report_skipped
from bevlab.lit.checkpointing import RandomStateInCheckpoint
from bevlab.lit.schedule import (
    OptimiserFactory,
    SchedulerFactory,
    default_optimiser,
    lightning_optimisation,
    warmup_cosine,
)
from bevlab.losses.motion import dynamic_probability, flow_smoothness, mask_dynamic
from bevlab.metrics import MaskedIoU
from bevlab.models.weights import load_prefixed_weights
from bevlab.render.pixels import RenderedPixels

log = logging.getLogger(__name__)


class BEVTask(RandomStateInCheckpoint, L.LightningModule):
    def __init__(
        self,
        model: nn.Module,
        renderer: nn.Module | None,
        loss_terms: dict[str, nn.Module],
        loss_weights: dict[str, float],
        mode: str,
        num_classes: int,
        multilabel: bool,
        class_names: list[str],
        optimizer: OptimiserFactory | None = None,
        scheduler: SchedulerFactory = warmup_cosine,
        max_steps: int = 1000,
        init_ckpt: str | None = None,
        on_nonfinite: str = "stop",
        dynamic_classes: torch.Tensor | None = None,
        flow_head: nn.Module | None = None,
        flow_smoothness: float = 0.0,
        flow_gate: torch.Tensor | None = None,
        moved_m: float | None = None,
    ):
        super().__init__()
        if on_nonfinite not in ("stop", "skip"):
            raise ValueError(f"trainer.on_nonfinite: expected stop or skip, got '{on_nonfinite}'")
        self.on_nonfinite, self.nonfinite_skipped = on_nonfinite, 0
        self.skipped_samples: list[str] = []
        if mode not in ("rendbev", "supervised", "finetune"):
            raise ValueError(f"mode: expected rendbev, supervised or finetune, got '{mode}'")
        if mode == "rendbev" and renderer is None:
            raise ValueError("mode=rendbev needs a renderer (config group 'renderer')")
        self.model, self.renderer = model, renderer
        # motion-aware RendBEV: (C,) bool of classes supervised on the reference frame only
        # (masking), or a BEV flow head on the network's features that the renderer follows,
        # optionally gated by the (detached) predicted probability of the (C,) flow_gate
        # classes: zero where nothing that moves is predicted
        # (with moved_m: masked only where the object seen moved more than moved_m metres
        # between the reference and the target time, by the batch's tgt_speed)
        self.dynamic_classes, self.moved_m = dynamic_classes, moved_m
        self.flow_head, self.flow_gate = flow_head, flow_gate
        self.loss_terms = nn.ModuleDict(loss_terms)
        self.loss_weights = dict(loss_weights)
        if flow_head is not None:
            self.loss_weights["flow_smoothness"] = flow_smoothness
        self.mode, self.num_classes, self.multilabel = mode, num_classes, multilabel
        self.class_names = list(class_names)
        self.make_optimizer = optimizer or default_optimiser(2e-3)
        self.make_scheduler, self.max_steps = scheduler, max_steps
        self.val_iou = MaskedIoU(num_classes, multilabel)
        self.timing: dict[str, float] = {"forward": 0.0, "render_loss": 0.0, "n": 0}
        if mode == "finetune":
            if not init_ckpt:
                raise ValueError(
                    "mode=finetune needs init_ckpt (a RendBEV or supervised checkpoint path)"
                )
            self.load_model_weights(init_ckpt)

    def load_model_weights(self, path: str) -> None:
        load_prefixed_weights(
            self.model, path, "model.", "checkpoint does not match the model config"
        )

    def forward(self, batch: dict) -> torch.Tensor:
        return self.model(batch["image"], batch["K"], batch["T_bev_cam"])

    @property
    def ray_stride(self) -> int:
        """The renderer renders every s-th pixel of every s-th row of the targets."""
        return getattr(self.renderer, "ray_stride", 1)

    @property
    def _object_aware(self) -> bool:
        """The renderer reads the PV targets (object-aware rendering, ``render.segments``)."""
        return getattr(self.renderer, "segments", None) is not None

    def render(
        self, batch: dict, bev: torch.Tensor, flow: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``bev`` (B, C, Hb, Wb) rendered into the batch's target views: (B, S, C, H', W')
        and valid (B, S, H', W'), with every input the renderer reads from the batch (the
        world's occupancy, the target images, the PV targets) and the BEV flow."""
        extra = {k: batch[k] for k in ("occupancy", "tgt_image") if k in batch}
        if flow is not None:
            extra.update(flow=flow, tgt_dt=batch["tgt_dt"])
        if self._object_aware:
            extra["tgt_semantics"] = batch["tgt_semantics"]
        return self.renderer(
            bev, batch["tgt_depth"], batch["tgt_K"], batch["T_ref_tgt"], batch["T_bev_cam"], **extra
        )

    def render_pixels(
        self, batch: dict, bev: torch.Tensor, flow: torch.Tensor | None = None
    ) -> RenderedPixels:
        """What ``render`` gives, at the valid pixels only: the depth renderer samples
        nothing else (``DepthRenderer.render_pixels``), another renderer's dense output
        is packed."""
        if not hasattr(self.renderer, "render_pixels"):
            return RenderedPixels.from_dense(*self.render(batch, bev, flow))
        extra = {"flow": flow, "tgt_dt": batch["tgt_dt"]} if flow is not None else {}
        if self._object_aware:
            extra["tgt_semantics"] = batch["tgt_semantics"]
        return self.renderer.render_pixels(
            bev, batch["tgt_depth"], batch["tgt_K"], batch["T_ref_tgt"], batch["T_bev_cam"], **extra
        )

    def supervised_pixels(
        self, batch: dict, bev: torch.Tensor, flow: torch.Tensor | None = None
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

    def _losses(self, batch: dict) -> dict[str, torch.Tensor]:
        t0 = time.perf_counter()
        flow = None
        if self.flow_head is not None and self.mode == "rendbev":
            feats = self.model.features(batch["image"], batch["K"], batch["T_bev_cam"])
            bev, raw_flow = self.model.head(feats), self.flow_head(feats)
            flow = raw_flow
            if self.flow_gate is not None:
                flow = raw_flow * dynamic_probability(bev.detach(), self.flow_gate, self.multilabel)
        else:
            bev = self(batch)
        t1 = time.perf_counter()
        if self.mode == "rendbev":
            if "bev_target" in batch:
                raise RuntimeError(
                    "mode=rendbev received a batch with BEV labels: no BEV label may reach training"
                )
            px, target, valid = self.supervised_pixels(batch, bev, flow)
            pred = px.values[None]
        else:
            pred, target, valid = bev, batch["bev_target"], batch["bev_valid"]
        try:
            out = {name: term(pred, target, valid) for name, term in self.loss_terms.items()}
        except BackendCompilerFailed as e:
            raise RuntimeError(
                "loss.compile=true: compiling the loss terms failed (torch.compile needs a "
                "C++ compiler on the CPU, Triton on CUDA); set loss.compile=false to run them eager"
            ) from e
        if flow is not None:  # the prior is on the head's flow: objects move as a whole
            out["flow_smoothness"] = flow_smoothness(raw_flow)
        self.timing["forward"] += t1 - t0
        self.timing["render_loss"] += time.perf_counter() - t1
        self.timing["n"] += 1
        return out

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor | None:
        """The weighted sum of the loss terms. A non-finite term stops the run (the last
        checkpoint is kept) or, with ``on_nonfinite='skip'``, skips the batch (no
        optimiser step) and counts it. Samples dropped for bad files are collected in
        ``skipped_samples`` (printed at each epoch end)."""
        self.skipped_samples.extend(batch.get("skipped", []))
        if not batch["meta"]:
            return None
        terms = self._losses(batch)
        # one host synchronisation a step for all terms; the terms are named only on failure
        if not torch.stack([v.detach() for v in terms.values()]).isfinite().all():
            name, value = next((n, v) for n, v in terms.items() if not torch.isfinite(v))
            ids = [f"{m['seq_id']}:{m['frame']}" for m in batch["meta"]]
            msg = (
                f"step {self.global_step}: loss term '{name}' is {value.item()} for batch {ids[:8]}"
            )
            if self.on_nonfinite == "stop":
                raise FloatingPointError(msg)
            self.nonfinite_skipped += 1
            log.warning("skipped: %s (%d so far)", msg, self.nonfinite_skipped)
            return None
        for name, value in terms.items():
            self.log(f"train/{name}", value, prog_bar=False, batch_size=len(batch["meta"]))
        loss = self.total_loss(terms)
        self.log("train/loss", loss, prog_bar=True, batch_size=len(batch["meta"]))
        return loss

    def total_loss(self, terms: dict[str, torch.Tensor]) -> torch.Tensor:
        """The weighted sum of named loss terms (``loss.terms.<name>.weight``, 1 if unset)."""
        return sum(self.loss_weights.get(n, 1.0) * v for n, v in terms.items())

    def on_train_epoch_end(self) -> None:
        report_skipped(self.skipped_samples, f"epoch {self.current_epoch}")
        self.skipped_samples = []

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        if not batch["meta"]:
            return
        self.val_iou.update(self(batch), batch["bev_target"], batch["bev_valid"])

    def on_validation_epoch_end(self) -> None:
        res = self.val_iou.compute()
        self.log("val/mIoU", res["miou"], prog_bar=True)
        for name, v in zip(self.class_names, res["iou"]):
            self.log(f"val/IoU/{name}", v)
        self.val_iou.reset()

    def configure_optimizers(self):
        return lightning_optimisation(
            self.parameters(), self.make_optimizer, self.make_scheduler, self.max_steps
        )
