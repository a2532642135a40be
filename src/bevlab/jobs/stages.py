"""Jobs and recipes: ``train`` runs one job, or a recipe's ``stages`` one after the other
(e.g. a density field, RendBEV pretraining, then fine-tuning); the stages recipes share
(pretraining, a density field) are runs of the run store (``bevlab.runs``) under their
own key, so every recipe whose stage computes the same reuses them; after a job, the
runs of the shorter budgets its ``trainer.branches`` names (``bevlab.jobs.branches``)."""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from bevlab.config import config_hash, with_stage_overrides
from bevlab.jobs.branches import branch_config, branch_steps, seed_branch
from bevlab.jobs.checks import check_job
from bevlab.jobs.fit import train_stage
from bevlab.jobs.job import build_job
from bevlab.jobs.records import write_json
from bevlab.metrics import read_counts
from bevlab.results import read_metrics
from bevlab.runs import Run, store_root

log = logging.getLogger(__name__)
# a recipe's stages of these modes are runs of their own, shared by every recipe whose
# stage computes the same: a density field, a RendBEV pretraining
SHARED_MODES = ("density", "rendbev")


def train(cfg: DictConfig, run_dir: Path | None = None, callbacks: list | None = None) -> dict:
    """One training job, or a recipe of ``stages`` (e.g. RendBEV pretraining, then
    fine-tuning), in ``run_dir`` (default: the run store's ``<outputs>/runs/<run key>``,
    ``bevlab.runs``); returns its metrics.

    The run store's policy: the directory is held for the job (a second process with the
    same directory fails at once), a directory that holds another configuration is refused,
    a run that finished there (its ``metrics.json`` checked at its last step) is reused, an
    unfinished one resumes. ``callbacks`` (e.g. a pruning callback) join the trainer of the
    job, or of the last stage. Then the branches of ``trainer.branches`` (``train_branches``)."""
    run = Run.of(cfg) if run_dir is None else Run(cfg, Path(run_dir))
    job = None if cfg.get("stages") else check_job(cfg)
    for overrides in (cfg.get("stages") or {}).values():
        # a stage's config gains the checkpoints of the stages before it: built again then
        check_job(stage_config(cfg, overrides), untrained=True)
    with run.claim():
        problem = run.problem()
        if problem is None:
            log.info("%s: finished before; its result is reused", run.path)
            metrics = read_metrics(run.path / "metrics.json")
        else:
            if problem != "missing":
                log.warning("%s: training again (it resumes from its last checkpoint)", problem)
            if job is not None:
                metrics = train_stage(job, run.path, callbacks)
            else:
                metrics = train_recipe(cfg, run.path, callbacks)
    train_branches(cfg, run.path)
    return metrics


def train_branches(cfg: DictConfig, stem_dir: Path) -> None:
    """Each budget of ``trainer.branches`` trained as its own run of the store, resumed from
    the stem's checkpoint at its cool-down start (``bevlab.jobs.branches``); a finished
    branch is reused (``train``)."""
    for budget in branch_steps(cfg):
        branch = Run.of(branch_config(cfg, budget))
        seed_branch(stem_dir, budget, branch)
        train(branch.cfg)


def recipe_stages(cfg: DictConfig) -> Iterator[tuple[str, DictConfig]]:
    """Each stage of the recipe ``cfg`` (name, config) as ``train_recipe`` trains it: its
    ``stage_config``, and after a density stage, that field (its ``last.ckpt`` where
    ``train_shared_stage`` trains it) as ``renderer.density.checkpoint`` of the later
    stages, unless the recipe's pretraining is given by path (``pretrained_ckpt``: no
    field is trained)."""
    field_ckpt = None
    for name, overrides in cfg.stages.items():
        stage = stage_config(cfg, overrides)
        if field_ckpt is not None:
            OmegaConf.update(stage, "renderer.density.checkpoint", field_ckpt)
        if stage.mode == "density" and not cfg.get("pretrained_ckpt"):
            field_ckpt = str(shared_checkpoint(stage))
        yield name, stage


def train_recipe(cfg: DictConfig, run_dir: Path, callbacks: list | None = None) -> dict:
    """The stages of a checked recipe, one after the other (see ``train``)."""
    ckpt = cfg.get("pretrained_ckpt")
    metrics: dict = {}
    counts: dict = {}  # counts.json: each stage's under <stage>/, the last one's also bare
    last_counts: dict = {}
    done: dict = {}  # the metrics of the last stage that ran
    stage_dirs: dict[str, str] = {}  # written to stages.json: where each stage trained
    for name, stage in recipe_stages(cfg):
        if stage.mode in SHARED_MODES:
            if ckpt:  # the pretraining given by path (it needs no field)
                if stage.mode == "rendbev":
                    stage_dirs[name] = os.path.relpath(Path(ckpt).parent.parent, run_dir.parent)
                continue
            last, done, stage_dir = train_shared_stage(stage)
            if stage.mode == "rendbev":
                ckpt = last
            metrics.update(stage_metrics(name, done))
        else:
            if stage.mode == "finetune":
                OmegaConf.update(stage, "init_ckpt", ckpt, force_add=True)
            stage_dir = run_dir / name
            stage_dir.mkdir(parents=True, exist_ok=True)
            OmegaConf.save(stage, stage_dir / "config.yaml", resolve=True)
            done = train_stage(build_job(stage), stage_dir, callbacks)
            metrics.update(stage_metrics(name, done))
        stage_dirs[name] = os.path.relpath(stage_dir, run_dir.parent)
        last_counts = read_counts(stage_dir / "counts.json")
        counts.update({f"{name}/{k}": v for k, v in last_counts.items()})
    # the recipe's result is its last stage's, also unprefixed (DESIGN "Outputs")
    metrics.update(
        {
            k: v
            for k, v in done.items()
            if k.startswith(("val/", "curve/")) or k in ("step", "epoch")
        }
    )
    counts.update({k: v for k, v in last_counts.items() if k == "val"})
    write_json(run_dir / "stages.json", stage_dirs)
    write_json(run_dir / "counts.json", counts)
    write_json(run_dir / "metrics.json", metrics)
    return metrics


def shared_stage_dir(stage: DictConfig) -> Path:
    """Where a stage that recipes share trains: the run store's directory of its key."""
    return store_root(stage) / config_hash(stage)


def shared_checkpoint(stage: DictConfig) -> Path:
    """The last checkpoint of a stage that recipes share, which later stages start from."""
    return shared_stage_dir(stage) / "checkpoints" / "last.ckpt"


def train_shared_stage(stage: DictConfig) -> tuple[str, dict, Path]:
    """Train a stage that recipes share as a run of its own key (``shared_stage_dir``;
    waiting for a process training it already), unless it finished there; returns its
    last checkpoint, its metrics and its directory."""
    run, last = Run(stage, shared_stage_dir(stage)), shared_checkpoint(stage)
    with run.claim(wait=True):
        problem = run.problem()
        if problem is None and not last.is_file():
            # the later stages start from its checkpoint: without it the stage is trained
            # again (from scratch; its config, and so its result, is the same)
            problem = f"{last}: missing, though the stage finished"
        if problem is None:
            metrics = read_metrics(run.path / "metrics.json")
        else:
            if problem != "missing":
                log.warning("%s: training the stage again (it resumes where it can)", problem)
            metrics = train_stage(build_job(stage), run.path)
    return str(last), metrics, run.path


def stage_metrics(name: str, metrics: dict) -> dict:
    """A stage's scalar metrics under ``<stage>/`` (``pretrain/val/mIoU``, ``pretrain/epoch``)."""
    return {f"{name}/{k}": v for k, v in metrics.items() if not isinstance(v, dict)}


def stage_config(cfg: DictConfig, overrides) -> DictConfig:
    """A copy of ``cfg`` without ``stages`` and ``pretrained_ckpt`` (the recipe's), with a
    stage's dotted-key overrides applied."""
    stage = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    assert isinstance(stage, DictConfig)
    stage.pop("stages")
    stage.pop("pretrained_ckpt", None)
    return with_stage_overrides(stage, overrides)
