"""Fitting one job, the same skeleton for BEV jobs (rendbev, supervised, finetune) and a
density field's (density): seed, data, task, Trainer, fit (resuming from
``checkpoints/last.ckpt``), the step reached, evaluation, ``metrics.json``, the summary."""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import lightning as L
import torch
from lightning.pytorch.utilities.exceptions import SIGTERMException
from omegaconf import DictConfig

from bevlab.data.collate import collate
from bevlab.data.datamodule import BEVDataModule, bev_grid, build_datamodule
from bevlab.geometry import BEVGrid
from bevlab.jobs.build import build_density_task, build_task
from bevlab.jobs.checks import COUNT_ON, check_trained, check_training_split
from bevlab.jobs.evaluation import evaluate_bev, evaluate_density
from bevlab.jobs.records import environment, peak_memory, write_json
from bevlab.jobs.summary import print_depth_table, print_iou_table
from bevlab.jobs.trainers import configure_process, learning_curve, make_trainer
from bevlab.lit.callbacks import StepTimer
from bevlab.lit.checkpointing import AtomicCheckpointIO
from bevlab.lit.task import BEVTask
from bevlab.losses import count_multiclass, count_multilabel


def training_targets(
    task: BEVTask, sample: dict, count_on: str, grid: BEVGrid | None = None
) -> tuple:
    """The targets and valid mask of one training sample that the class weights count:
    its BEV labels (supervised modes); in RendBEV, the PV labels of its target frames,
    every pixel (``pv``, the thesis' count, sky included) or only those the renderer
    puts on the BEV grid (``rendered``: the pixels the loss reads, through
    ``BEVTask.supervised_pixels`` on a zero BEV of ``grid``; its validity is geometry
    alone)."""
    if task.mode != "rendbev":
        return sample["bev_target"][None], sample["bev_valid"][None]
    if count_on == "pv":
        return sample["tgt_semantics"], sample["tgt_valid"]
    batch = collate([sample])
    bev = torch.zeros(1, task.num_classes, *grid.shape)
    with torch.no_grad():
        _, target, valid = task.supervised_pixels(batch, bev)
    return target, valid


def estimate_class_weights(
    task: BEVTask,
    dm: BEVDataModule,
    run_dir: Path,
    max_samples: int = 64,
    count_on: str = "pv",
    grid: BEVGrid | None = None,
) -> dict:
    """Count positives/negatives (multilabel) or class frequencies (multiclass) of the
    training targets (``training_targets``; ``loss.count_on``, ``rendered`` on ``grid``)
    once before fit, set them on the loss terms, save them."""
    if count_on not in COUNT_ON:
        raise ValueError(f"loss.count_on: expected one of {COUNT_ON}, got '{count_on}'")
    if count_on == "rendered" and grid is None:
        raise ValueError("loss.count_on=rendered: counting the rendered pixels needs the grid")
    ds = dm.train_set
    idx = torch.linspace(0, len(ds) - 1, min(max_samples, len(ds))).long().tolist()
    pos = neg = counts = None
    for i in idx:
        s = ds[i]
        if "skipped" in s:
            continue
        t, v = training_targets(task, s, count_on, grid)
        if task.multilabel:
            p, n = count_multilabel(t, v)
            pos, neg = (p, n) if pos is None else (pos + p, neg + n)
        else:
            c = count_multiclass(t, v, task.num_classes)
            counts = c if counts is None else counts + c
    out = {}
    for name, term in task.loss_terms.items():
        if task.multilabel and hasattr(term, "set_counts"):
            term.set_counts(pos, neg)
            out[name] = {"pos_weight": term.pos_weight.tolist()}
        elif not task.multilabel and getattr(term, "estimate_weights", False):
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


def reached_step(
    cfg: DictConfig, trainer: L.Trainer, task: L.LightningModule, run_dir: Path
) -> tuple[int, int]:
    """The (step, epoch) the fit reached, checked against ``trainer.max_steps``. A spawned
    fit trained in child processes: the weights and the count come from its checkpoint."""
    step, epoch = int(trainer.global_step), int(trainer.current_epoch)
    if "spawn" in str(cfg.trainer.get("strategy", "")):
        last = run_dir / "checkpoints" / "last.ckpt"
        task.load_model_weights(str(last))
        ck = AtomicCheckpointIO().load_checkpoint(last)
        step, epoch = int(ck["global_step"]), int(ck["epoch"])
    check_trained(step, cfg, run_dir)
    return step, epoch


def train_stage(cfg: DictConfig, run_dir: Path, callbacks: list | None = None) -> dict:
    """Fit one checked job in ``run_dir`` (resuming from ``checkpoints/last.ckpt`` if
    present), evaluate it on val, write ``metrics.json`` and print the summary: a BEV
    job's IoU beside the baselines (``counts.json`` too), a density field's depth errors."""
    t_start = time.time()
    density = cfg.mode == "density"
    L.seed_everything(cfg.seed, workers=True)
    configure_process(cfg.trainer)
    dm = build_datamodule(cfg, cfg.mode)
    dm.prepare_data()
    dm.setup("fit")
    check_training_split(cfg, dm)
    if density:
        task, weights = build_density_task(cfg), None
    else:
        task = build_task(cfg, cfg.mode, init_ckpt=cfg.get("init_ckpt"))
        weights = estimate_class_weights(
            task, dm, run_dir, count_on=cfg.loss.get("count_on", "pv"), grid=bev_grid(cfg)
        )
    timer = StepTimer()
    curve = learning_curve(cfg, run_dir)
    trainer = make_trainer(cfg, run_dir, timer, callbacks, curve)
    fit(trainer, task, dm, run_dir)
    step, epoch = reached_step(cfg, trainer, task, run_dir)
    metrics = evaluate_density(cfg, dm, task) if density else evaluate_bev(cfg, dm, task, run_dir)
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
    if not density:
        metrics.update(nonfinite_skipped=task.nonfinite_skipped, class_weights=weights)
    write_json(run_dir / "metrics.json", metrics)
    where = f"{cfg.dataset.name}, {cfg.mode}, step {step}"
    if density:
        print_depth_table(
            metrics, f"density field, val depth inside {list(cfg.field.eval_range)} m ({where})"
        )
    else:
        model_name = "RendBEV" if cfg.mode == "rendbev" else cfg.mode
        print_iou_table(
            metrics, list(cfg.dataset.class_names), "val", f"val IoU ({where})", model_name
        )
    return metrics
