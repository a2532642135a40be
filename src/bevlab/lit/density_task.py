"""DensityFieldTask: self-supervised training of a density field (``mode=density``).

A batch is a RendBEV batch with target images (``data.target_images=true``): the
reference frame's ``image`` and ``K`` are reconstructed from the other target frames
(``tgt_image``, ``tgt_K``, ``T_ref_tgt``; the reference frame itself, ``tgt_is_ref``, is
left out) at the depth the field renders along the reference rays: samples uniform in
disparity between ``near`` and ``far`` (jittered in training), rendered depth
sum_i w_i z_i. Loss: photometric (SSIM + L1, per-pixel minimum over sources) plus
``smoothness`` x edge-aware smoothness of inverse depth. Validation: the rendered depth
of the reference frame against its depth in the batch (``tgt_depth`` of the reference
frame: the world's depth with ``ablation.targets.depth_source=gt``) inside
``eval_range`` metres: AbsRel, RMSE, delta < 1.25.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from pathlib import Path

import lightning as L
import torch
import torch.nn.functional as F
from torchmetrics import MeanAbsolutePercentageError, MeanMetric, MeanSquaredError

from bevlab.data.collate import report_skipped
from bevlab.formats.files import atomic_write_bytes
from bevlab.geometry import normalise_pixels, pixel_grid
from bevlab.lit.checkpointing import RandomStateInCheckpoint, ResumesInCheckpoint
from bevlab.lit.schedule import (
    OptimiserFactory,
    SchedulerFactory,
    default_optimiser,
    lightning_optimisation,
    warmup_cosine,
)
from bevlab.models.weights import load_prefixed_weights
from bevlab.render.density.field import DensityField
from bevlab.render.density.photometric import edge_aware_smoothness, reconstruction_loss
from bevlab.render.volumetric import composite_weights, disparity_samples


def upsample_strided(x: torch.Tensor, stride: int, height: int, width: int) -> torch.Tensor:
    """Bilinear upsampling of values (B, C, h, w) at the pixels (stride * i, stride * j) of
    a (height, width) image to all its pixels (beyond the last strided row or column the
    edge value is kept)."""
    B, _, h, w = x.shape
    v, u = torch.meshgrid(
        torch.arange(height, device=x.device, dtype=x.dtype) / stride,
        torch.arange(width, device=x.device, dtype=x.dtype) / stride,
        indexing="ij",
    )
    g = torch.stack([2 * u / max(w - 1, 1) - 1, 2 * v / max(h - 1, 1) - 1], -1)
    return F.grid_sample(
        x, g.expand(B, height, width, 2), align_corners=True, padding_mode="border"
    )


class DensityFieldTask(ResumesInCheckpoint, RandomStateInCheckpoint, L.LightningModule):
    def __init__(
        self,
        field: DensityField,
        samples: int = 32,
        ssim_weight: float = 0.85,
        smoothness: float = 1e-3,
        optimizer: OptimiserFactory | None = None,
        scheduler: SchedulerFactory = warmup_cosine,
        max_steps: int = 1000,
        eval_range: tuple[float, float] = (3.0, 50.0),
        ray_stride: int = 1,
    ):
        super().__init__()
        if ray_stride < 1:
            raise ValueError(f"field.ray_stride: expected >= 1, got {ray_stride}")
        self.field, self.samples, self.ray_stride = field, samples, ray_stride
        self.ssim_weight, self.smoothness = ssim_weight, smoothness
        self.make_optimizer = optimizer or default_optimiser(5e-4)
        self.make_scheduler, self.max_steps = scheduler, max_steps
        self.eval_range = tuple(eval_range)
        self.abs_rel = MeanAbsolutePercentageError()
        self.rmse = MeanSquaredError(squared=False)
        self.delta1 = MeanMetric()
        self.val_photometric = MeanMetric()
        self.timing: dict[str, float] = {"forward": 0.0, "render_loss": 0.0, "n": 0}
        self.predict_out: Path | None = None  # where predict writes the split's depth errors
        self.predict_results: dict | None = None  # and what it found, in this process
        self.skipped_samples: list[str] = []

    def load_model_weights(self, path: str) -> None:
        """The field's weights (``field.*``) of a Lightning checkpoint."""
        load_prefixed_weights(
            self.field, path, "field.", "checkpoint does not match the field config"
        )

    def render_depth(self, image: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
        """z-depth (B, H, W) in metres rendered by the field along the rays of ``image``
        (B, 3, H, W) (``K`` is not needed: rays are addressed by their pixels). Rays are
        cast at every ``ray_stride``-th pixel and the depth is upsampled bilinearly to the
        image (monodepth2 computes its losses likewise from upsampled coarse depth)."""
        B, _, H, W = image.shape
        s = self.ray_stride
        feats = self.field.encode(image)
        px = pixel_grid(H, W, device=image.device, dtype=image.dtype)[::s, ::s]
        h, w = px.shape[:2]
        uv = normalise_pixels(px.reshape(-1, 2), H, W).expand(B, h * w, 2)
        f = self.field.ray_features(feats, uv)
        z = disparity_samples(
            (B, h * w),
            self.samples,
            self.field.near,
            self.field.far,
            self.training,
            image.device,
            image.dtype,
        )
        weights = composite_weights(self.field.densities(f, uv, z), z)
        depth = (weights * z).sum(-1).reshape(B, 1, h, w)
        if s > 1:
            depth = upsample_strided(depth, s, H, W)
        return depth[:, 0]

    def _losses(self, batch: dict) -> dict[str, torch.Tensor]:
        if "tgt_image" not in batch:
            raise ValueError(
                "mode=density needs the target images in the batch (data.target_images=true; "
                "+experiment=density_field sets it)"
            )
        t0 = time.perf_counter()
        image = batch["image"]
        depth = self.render_depth(image, batch["K"])
        t1 = time.perf_counter()
        photometric, _ = reconstruction_loss(
            image,
            batch["tgt_image"],
            depth,
            batch["K"],
            batch["tgt_K"],
            batch["T_ref_tgt"],
            ~batch["tgt_is_ref"],
            self.ssim_weight,
        )
        smoothness = edge_aware_smoothness(depth, image)
        self.timing["forward"] += t1 - t0  # the field (StepTimer's split)
        self.timing["render_loss"] += time.perf_counter() - t1  # warping and losses
        self.timing["n"] += 1
        return {"photometric": photometric, "smoothness": smoothness, "depth": depth.detach()}

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor | None:
        if not batch["meta"]:
            return None
        out = self._losses(batch)
        loss = out["photometric"] + self.smoothness * out["smoothness"]
        if not torch.isfinite(loss):
            raise FloatingPointError(
                f"step {self.global_step}: density field loss is {loss.item()}"
            )
        n = len(batch["meta"])
        self.log("train/photometric", out["photometric"], batch_size=n)
        self.log("train/smoothness", out["smoothness"], batch_size=n)
        self.log("train/loss", loss, prog_bar=True, batch_size=n)
        return loss

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        if not batch["meta"]:
            return
        out = self._losses(batch)
        self.val_photometric.update(out["photometric"])
        self.update_depth_metrics(out["depth"], batch)

    def update_depth_metrics(self, depth: torch.Tensor, batch: dict) -> None:
        """Accumulate the depth errors of ``depth`` (B, H, W) against the reference frame's
        depth in the batch, inside ``eval_range``; batches without the reference frame
        among the targets have no ground truth and are left out."""
        has_ref = batch["tgt_is_ref"].any(1)
        if not has_ref.any():
            return
        ref = batch["tgt_is_ref"][has_ref].float().argmax(1)
        gt = batch["tgt_depth"][has_ref, ref]
        pred = depth[has_ref]
        ok = (gt >= self.eval_range[0]) & (gt <= self.eval_range[1])
        if not ok.any():
            return
        p, g = pred[ok], gt[ok]
        self.abs_rel.update(p, g)
        self.rmse.update(p, g)
        self.delta1.update((torch.maximum(p / g, g / p) < 1.25).float())

    def depth_metrics(self) -> dict[str, float]:
        """The accumulated depth errors (``val/depth/abs_rel`` ...), summed across
        processes, then reset; a metric nothing was accumulated into is left out (each is
        computed on every process, the sum being a collective)."""
        metrics = {
            "val/depth/abs_rel": self.abs_rel,
            "val/depth/rmse": self.rmse,
            "val/depth/delta1": self.delta1,
            "val/photometric": self.val_photometric,
        }
        out = {}
        with warnings.catch_warnings():  # a metric not updated (on this process) computes nan
            warnings.filterwarnings("ignore", ".*was called before the ``update`` method.*")
            for name, m in metrics.items():
                v = float(m.compute())
                if math.isfinite(v):
                    out[name] = v
                m.reset()
        return out

    def predict_step(self, batch: dict, batch_idx: int) -> None:
        """Evaluation of a split (``bevlab.jobs.evaluation.evaluate_density``): the rendered depth's errors
        accumulated; ``on_predict_epoch_end`` keeps them in ``predict_results`` and writes
        them to ``predict_out`` (rank 0), for a launcher whose processes were spawned."""
        self.skipped_samples.extend(batch["skipped"])
        if batch["meta"]:
            self.update_depth_metrics(self.render_depth(batch["image"], batch["K"]), batch)

    def on_predict_epoch_end(self) -> None:
        self.predict_results = self.depth_metrics()  # summed across processes: every rank
        report_skipped(self.skipped_samples, "val evaluation")
        self.skipped_samples = []
        if self.trainer.is_global_zero and self.predict_out is not None:
            atomic_write_bytes(self.predict_out, json.dumps(self.predict_results).encode())

    def on_validation_epoch_end(self) -> None:
        for k, v in self.depth_metrics().items():
            self.log(k, v)

    def configure_optimizers(self):
        return lightning_optimisation(
            self.parameters(), self.make_optimizer, self.make_scheduler, self.max_steps
        )
