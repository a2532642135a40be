"""Fitting one built job, the same skeleton for BEV jobs (rendbev, supervised, finetune) and
a density field's (density): data, class weights, Trainer, fit (resuming from
``checkpoints/last.ckpt``), the step reached, evaluation, ``metrics.json``, the summary."""

from __future__ import annotations

import time
import warnings
from pathlib import Path
from typing import Any

import lightning as L
import torch
from lightning.pytorch.utilities.exceptions import SIGTERMException

from bevlab.data.collate import collate
from bevlab.data.datamodule import BEVDataModule
from bevlab.data.label_space import LabelSpace
from bevlab.jobs.checks import COUNT_ON, check_trained, check_training_split
from bevlab.jobs.evaluation import evaluate_bev, evaluate_density
from bevlab.jobs.job import Job
from bevlab.jobs.records import environment, peak_memory, write_json
from bevlab.jobs.summary import print_depth_table, print_iou_table
from bevlab.jobs.trainers import configure_process
from bevlab.lit.callbacks import StepTimer
from bevlab.lit.checkpointing import AtomicCheckpointIO
from bevlab.lit.density_task import DensityFieldTask
from bevlab.lit.supervision import RenderingSupervision
from bevlab.lit.task import BEVTask
from bevlab.losses import count_multiclass, count_multilabel


def training_targets(
    sample: dict, space: LabelSpace, supervision: RenderingSupervision | None, count_on: str
) -> tuple:
    """The targets and valid mask of one training sample that the class weights count:
    its BEV labels (supervised modes: no ``supervision``); in RendBEV, the PV labels of
    its target frames, every pixel (``pv``, the thesis' count, sky included) or only those
    the renderer puts on the BEV grid (``rendered``: the pixels the loss reads, through
    ``supervision.supervised_pixels`` on a zero BEV of the space's grid; its validity is
    geometry alone)."""
    if supervision is None:
        return sample["bev_target"][None], sample["bev_valid"][None]
    if count_on == "pv":
        return sample["tgt_semantics"], sample["tgt_valid"]
    batch = collate([sample])
    bev = torch.zeros(1, space.num_classes, *space.grid.shape)
    with torch.no_grad():
        _, target, valid = supervision.supervised_pixels(batch, bev)
    return target, valid


def estimate_class_weights(
    job: Job, run_dir: Path, max_samples: int = 64, count_on: str = "pv"
) -> dict:
    """Count positives/negatives (multilabel) or class frequencies (multiclass) of the
    job's training targets (``training_targets``; ``loss.count_on``) once before fit, set
    them on its loss terms, save them (``class_weights.json``)."""
    if count_on not in COUNT_ON:
        raise ValueError(f"loss.count_on: expected one of {COUNT_ON}, got '{count_on}'")
    if job.loss_terms is None:
        raise TypeError(f"job ({job.name}) has no loss terms to weight")
    space = job.space
    ds = job.datamodule.train_set
    idx = torch.linspace(0, len(ds) - 1, min(max_samples, len(ds))).long().tolist()
    pos = neg = counts = None
    for i in idx:
        s = ds[i]
        if "skipped" in s:
            continue
        t, v = training_targets(s, space, job.supervision, count_on)
        if space.multilabel:
            p, n = count_multilabel(t, v)
            pos, neg = (p, n) if pos is None or neg is None else (pos + p, neg + n)
        else:
            c = count_multiclass(t, v, space.num_classes)
            counts = c if counts is None else counts + c
    out = {}
    for name, module in job.loss_terms.items():
        term: Any = module  # a term's weights are duck-typed: set_counts and its weights
        if space.multilabel and hasattr(term, "set_counts"):
            term.set_counts(pos, neg)
            out[name] = {"pos_weight": term.pos_weight.tolist()}
        elif not space.multilabel and getattr(term, "estimate_weights", False):
            term.set_counts(counts)
            out[name] = {"class_weights": term.weight.tolist()}
    write_json(run_dir / "class_weights.json", out)
    return out


def fit(trainer: L.Trainer, task: L.LightningModule, dm: BEVDataModule, run_dir: Path) -> None:
    """``trainer.fit``, resuming from ``run_dir/checkpoints/last.ckpt`` if present (at any
    step: the datamodule's state puts the sampler where the run stopped)."""
    last = run_dir / "checkpoints" / "last.ckpt"
    try:
        with warnings.catch_warnings():
            # Lightning's warning counts only stateful DataLoaders; the datamodule resumes
            warnings.filterwarnings("ignore", "You're resuming from a checkpoint that ended")
            trainer.fit(task, datamodule=dm, ckpt_path=str(last) if last.is_file() else None)
    except SIGTERMException:
        raise SystemExit(143) from None  # checkpoint saved by SaveOnInterrupt


def reached_step(job: Job, trainer: L.Trainer, run_dir: Path) -> tuple[int, int]:
    """The (step, epoch) the fit reached, checked against ``trainer.max_steps``. A spawned
    fit trained in child processes: the weights and the count come from its checkpoint."""
    step, epoch = int(trainer.global_step), int(trainer.current_epoch)
    if job.trainers.spawned:
        last = run_dir / "checkpoints" / "last.ckpt"
        assert job.task is not None
        job.task.load_model_weights(str(last))
        ck = AtomicCheckpointIO().load_checkpoint(last)
        step, epoch = int(ck["global_step"]), int(ck["epoch"])
        job.task.resumed_at = tuple(ck.get("resumed_at", ()))
    check_trained(step, job.trainers.max_steps, run_dir)
    return step, epoch


def train_stage(job: Job, run_dir: Path, callbacks: list | None = None) -> dict:
    """Fit a checked job (``check_job``) in ``run_dir`` (resuming from
    ``checkpoints/last.ckpt`` if present), evaluate it on val, write ``metrics.json`` and
    print the summary: a BEV job's IoU beside the baselines (``counts.json`` too), a
    density field's depth errors."""
    t_start = time.time()
    cfg, task, dm = job.cfg, job.task, job.datamodule
    if task is None:
        raise TypeError(f"job ({job.name}) has no task to train")
    configure_process(cfg.trainer)
    dm.prepare_data()
    dm.setup("fit")
    check_training_split(job)
    density = isinstance(task, DensityFieldTask)
    weights = (
        None
        if density
        else estimate_class_weights(job, run_dir, count_on=cfg.loss.get("count_on", "pv"))
    )
    timer = StepTimer()
    curve = job.trainers.learning_curve(run_dir)
    trainer = job.trainers.fit(run_dir, timer, callbacks, curve)
    fit(trainer, task, dm, run_dir)
    step, epoch = reached_step(job, trainer, run_dir)
    metrics = evaluate_density(job) if density else evaluate_bev(job, run_dir)
    metrics.update(timer.summary(task))
    if curve is not None:
        final = {"step": step, "minutes": round(curve.train_seconds() / 60, 3)}
        curve.write(final | {"mIoU": metrics["val/mIoU"]})
        gain = curve.summary()["last_quarter_gain"]
        metrics.update({"curve/last_quarter_gain": gain} if gain is not None else {})
        metrics["curve/train_minutes"] = final["minutes"]
    metrics.update(
        {
            "step": step,
            "epoch": epoch,
            "wall_time_s": round(time.time() - t_start, 1),
            **peak_memory(),
            "environment": environment(),
        }
    )
    if task.resumed_at:  # wall time and peak RSS: this process's, since the last resume
        metrics["resumed_at"] = list(task.resumed_at)
    if isinstance(task, BEVTask):
        metrics.update(nonfinite_skipped=task.nonfinite_skipped, class_weights=weights)
        if task.skipped_in_fit:  # data.on_error=skip: the bad samples training went without
            metrics.setdefault("skipped_samples", {})["train"] = sorted(task.skipped_in_fit)
    write_json(run_dir / "metrics.json", metrics)
    where = f"{job.name}, step {step}"
    if density:
        print_depth_table(
            metrics, f"density field, val depth inside {list(cfg.field.eval_range)} m ({where})"
        )
    else:
        model_name = "RendBEV" if job.mode == "rendbev" else job.mode
        print_iou_table(
            metrics, list(job.space.class_names), "val", f"val IoU ({where})", model_name
        )
    return metrics
