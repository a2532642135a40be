"""BEVTask: one LightningModule for RendBEV pretraining, supervised training and fine-tuning.

Modes: ``rendbev`` (the BEV output is rendered into target views and supervised with PV
targets, ``bevlab.lit.supervision``; a batch that carries BEV labels is refused),
``supervised`` (BEV labels from scratch), ``finetune`` (supervised, from weights the builder
loaded). Losses are named, weighted terms (``LossTerms``); validation accumulates masked
IoU over the whole split.
"""

from __future__ import annotations

import logging
import time
from typing import cast

import lightning as L
import torch
from torch import nn
from torch._dynamo.exc import BackendCompilerFailed

from bevlab.data.batch import Batch
from bevlab.data.collate import report_skipped
from bevlab.data.label_space import LabelSpace
from bevlab.lit.checkpointing import RandomStateInCheckpoint, ResumesInCheckpoint
from bevlab.lit.schedule import (
    OptimiserFactory,
    SchedulerFactory,
    default_optimiser,
    lightning_optimisation,
    warmup_cosine,
)
from bevlab.lit.supervision import RenderingSupervision
from bevlab.losses.motion import dynamic_probability, flow_smoothness
from bevlab.losses.weighted import LossTerms
from bevlab.metrics import MaskedIoU
from bevlab.models.network import BEVNetwork
from bevlab.models.weights import load_prefixed_weights

log = logging.getLogger(__name__)


class BEVTask(ResumesInCheckpoint, RandomStateInCheckpoint, L.LightningModule):
    """The BEV network ``model`` on ``space`` (grid, classes, label kind) trained in
    ``mode``: with ``supervision`` (RendBEV: rendered into target views) or on BEV labels,
    by the weighted ``loss_terms``; ``flow_head`` (``+motion=flow``): a BEV flow on the
    network's features that the renderer follows, its smoothness prior weighted by
    ``flow_smoothness``, gated by the (detached) predicted probability of the (C,)
    ``flow_gate`` classes. A non-finite loss stops the run or, ``on_nonfinite='skip'``,
    skips the batch. The builder (``bevlab.jobs.build``) loads initial weights."""

    def __init__(
        self,
        *,
        model: nn.Module,
        space: LabelSpace,
        mode: str = "supervised",
        supervision: RenderingSupervision | None = None,
        loss_terms: LossTerms | None = None,
        optimizer: OptimiserFactory | None = None,
        scheduler: SchedulerFactory = warmup_cosine,
        max_steps: int = 1000,
        on_nonfinite: str = "stop",
        flow_head: nn.Module | None = None,
        flow_smoothness: float = 0.0,
        flow_gate: torch.Tensor | None = None,
    ):
        super().__init__()
        if on_nonfinite not in ("stop", "skip"):
            raise ValueError(f"trainer.on_nonfinite: expected stop or skip, got '{on_nonfinite}'")
        if mode not in ("rendbev", "supervised", "finetune"):
            raise ValueError(f"mode: expected rendbev, supervised or finetune, got '{mode}'")
        if mode == "rendbev" and supervision is None:
            raise ValueError("mode=rendbev needs a renderer (config group 'renderer')")
        self.on_nonfinite, self.nonfinite_skipped = on_nonfinite, 0
        self.skipped_samples: list[str] = []
        self.skipped_in_fit: set[str] = set()  # this process' fit, for metrics.json
        self.model, self.supervision = model, supervision
        self.flow_head, self.flow_gate = flow_head, flow_gate
        self.flow_weight = {"flow_smoothness": float(flow_smoothness)} if flow_head else {}
        self.loss_terms = loss_terms if loss_terms is not None else LossTerms({})
        self.mode, self.space = mode, space
        self.num_classes, self.multilabel = space.num_classes, space.multilabel
        self.make_optimizer = optimizer or default_optimiser(2e-3)
        self.make_scheduler, self.max_steps = scheduler, max_steps
        self.val_iou = MaskedIoU(space.num_classes, space.multilabel)
        self.timing: dict[str, float] = {"forward": 0.0, "render_loss": 0.0, "n": 0}

    def load_model_weights(self, path: str) -> None:
        """The network's weights from a BEV task's checkpoint at ``path``."""
        load_prefixed_weights(
            self.model, path, "model.", "checkpoint does not match the model config"
        )

    def forward(self, batch: Batch) -> torch.Tensor:
        return self.model(batch["image"], batch["K"], batch["T_bev_cam"])

    def _losses(self, batch: Batch) -> dict[str, torch.Tensor]:
        t0 = time.perf_counter()
        flow = None
        if self.flow_head is not None and self.mode == "rendbev":
            net = cast(BEVNetwork, self.model)  # the builder checked it has features()
            feats = net.features(batch["image"], batch["K"], batch["T_bev_cam"])
            bev, raw_flow = net.head(feats), self.flow_head(feats)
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
            assert self.supervision is not None  # checked in __init__
            px, target, valid = self.supervision.supervised_pixels(batch, bev, flow)
            pred = px.values[None]
        else:
            pred, target, valid = bev, batch["bev_target"], batch["bev_valid"]
        try:
            out = self.loss_terms.evaluate(pred, target, valid)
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

    def training_step(self, batch: Batch, batch_idx: int) -> torch.Tensor | None:
        """The weighted sum of the loss terms. A non-finite term stops the run (the last
        checkpoint is kept) or, with ``on_nonfinite='skip'``, skips the batch (no
        optimiser step) and counts it. Samples dropped for bad files are collected in
        ``skipped_samples`` (printed at each epoch end)."""
        self.skipped_samples.extend(batch.get("skipped", []))
        self.skipped_in_fit.update(batch.get("skipped", []))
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
        """The weighted sum of named loss terms (``loss.terms.<name>.weight``, 1 if unset)
        and the flow prior."""
        return self.loss_terms.total(terms, self.flow_weight)

    def on_train_epoch_end(self) -> None:
        report_skipped(self.skipped_samples, f"epoch {self.current_epoch}")
        self.skipped_samples = []

    def validation_step(self, batch: Batch, batch_idx: int) -> None:
        if not batch["meta"]:
            return
        self.val_iou.update(self(batch), batch["bev_target"], batch["bev_valid"])

    def on_validation_epoch_end(self) -> None:
        res = self.val_iou.compute()
        self.log("val/mIoU", res["miou"], prog_bar=True)
        for name, v in zip(self.space.class_names, res["iou"]):
            self.log(f"val/IoU/{name}", v)
        self.val_iou.reset()

    def configure_optimizers(self):
        return lightning_optimisation(
            self.parameters(), self.make_optimizer, self.make_scheduler, self.max_steps
        )
