"""Jobs and recipes: ``train`` runs one job, or a recipe's ``stages`` one after the other
(e.g. a density field, RendBEV pretraining, then fine-tuning); the stages recipes share
(pretraining, a density field) train once in stable directories keyed by what changes
them, and every recipe on the same data and model reuses them."""

from __future__ import annotations

import json
import logging
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from bevlab.config import short_hash
from bevlab.data.datamodule import build_datamodule
from bevlab.jobs.checks import check_job
from bevlab.jobs.fit import train_stage
from bevlab.jobs.records import write_json
from bevlab.metrics import read_counts
from bevlab.results import BadMetrics, read_metrics
from bevlab.run_lock import hold_run_dir

log = logging.getLogger(__name__)


def train(cfg: DictConfig, run_dir: Path, callbacks: list | None = None) -> dict:
    """One training job, or a recipe of ``stages`` (e.g. RendBEV pretraining, then fine-tuning).

    ``callbacks`` (e.g. a pruning callback) join the trainer of the job, or of the last stage.
    The run directory is held for the job (``bevlab.run_lock``): a second process with
    the same directory fails at once."""
    if not cfg.get("stages"):
        check_job(cfg)
        with hold_run_dir(run_dir):
            return train_stage(cfg, run_dir, callbacks)
    for overrides in cfg.stages.values():
        check_job(stage_config(cfg, overrides))
    with hold_run_dir(run_dir):
        return train_recipe(cfg, run_dir, callbacks)


def train_recipe(cfg: DictConfig, run_dir: Path, callbacks: list | None = None) -> dict:
    """The stages of a checked recipe, one after the other (see ``train``)."""
    build_datamodule(cfg, "rendbev")  # fails early on an unavailable dataset
    ckpt = cfg.get("pretrained_ckpt")
    field_ckpt = None  # a density stage's field, for the volumetric renderer of later stages
    metrics: dict = {}
    counts: dict = {}  # counts.json: each stage's under <stage>/, the last one's also bare
    last_counts: dict = {}
    done: dict = {}  # the metrics of the last stage that ran
    stage_dirs: dict[str, str] = {}  # written to stages.json: where each stage trained
    for name, overrides in cfg.stages.items():
        stage = stage_config(cfg, overrides)
        if field_ckpt is not None:
            OmegaConf.update(stage, "renderer.density.checkpoint", field_ckpt)
        if stage.mode == "density":
            if ckpt:
                continue  # the pretraining given by path needs no field
            stage_dir = field_dir(stage)
            field_ckpt, done = train_shared_stage(stage, stage_dir)
            metrics.update(stage_metrics(name, done))
        elif stage.mode == "rendbev":
            if ckpt:
                stage_dirs[name] = str(Path(ckpt).parent.parent)
                continue  # pretraining given by path
            stage_dir = pretrain_dir(stage)
            ckpt, done = train_shared_stage(stage, stage_dir)
            metrics.update(stage_metrics(name, done))
        else:
            if stage.mode == "finetune":
                OmegaConf.update(stage, "init_ckpt", ckpt, force_add=True)
            stage_dir = run_dir / name
            stage_dir.mkdir(parents=True, exist_ok=True)
            OmegaConf.save(stage, stage_dir / "config.yaml", resolve=True)
            done = train_stage(stage, stage_dir, callbacks)
            metrics.update(stage_metrics(name, done))
        stage_dirs[name] = str(stage_dir)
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


def train_shared_stage(stage: DictConfig, stage_dir: Path) -> tuple[str, dict]:
    """Train a stage that recipes share in its stable directory, unless it finished there
    (its ``metrics.json`` passes ``read_metrics`` at the stage's last step; a bad one is
    named and the stage resumes); returns its last checkpoint and its metrics."""
    with hold_run_dir(stage_dir, wait=True):
        try:
            return str(stage_dir / "checkpoints" / "last.ckpt"), read_metrics(
                stage_dir / "metrics.json", int(stage.trainer.max_steps)
            )
        except FileNotFoundError:
            pass
        except BadMetrics as e:
            log.warning("%s: training the stage again (it resumes from its last checkpoint)", e)
        stage_dir.mkdir(parents=True, exist_ok=True)
        OmegaConf.save(stage, stage_dir / "config.yaml", resolve=True)
        metrics = train_stage(stage, stage_dir)
    return str(stage_dir / "checkpoints" / "last.ckpt"), metrics


def stage_metrics(name: str, metrics: dict) -> dict:
    """A stage's scalar metrics under ``<stage>/`` (``pretrain/val/mIoU``, ``pretrain/epoch``)."""
    return {f"{name}/{k}": v for k, v in metrics.items() if not isinstance(v, dict)}


def stage_config(cfg: DictConfig, overrides) -> DictConfig:
    """A copy of ``cfg`` without ``stages``, with a stage's dotted-key overrides applied."""
    stage = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    stage.pop("stages")
    for key, value in overrides.items():
        OmegaConf.update(stage, key, value, force_add=True)
    return stage


def stable_dir(stage: DictConfig, kind: str, blocks: tuple[str, ...]) -> Path:
    """Stable directory ``<output_dir>/train/<kind>/<dataset>-<hash>`` of a stage that
    several recipes share, keyed by the config ``blocks`` that change it and by the seed,
    the target frames and the number of steps."""
    keys = {k: OmegaConf.to_container(stage[k], resolve=True) for k in blocks}
    keys["seed"] = stage.seed
    keys["targets"] = OmegaConf.to_container(stage.ablation.targets, resolve=True)
    keys["steps"] = stage.trainer.max_steps
    h = short_hash(json.dumps(keys, sort_keys=True))
    return Path(stage.paths.output_dir) / "train" / kind / f"{stage.dataset.name}-{h}"


def pretrain_dir(stage: DictConfig) -> Path:
    """A RendBEV pretraining, reused by every fine-tuning recipe on the same data and model."""
    return stable_dir(stage, "pretrain", ("dataset", "model", "renderer", "loss", "optim"))


def field_dir(stage: DictConfig) -> Path:
    """A density field's training, reused by every recipe on the same data."""
    return stable_dir(stage, "field", ("dataset", "field", "optim"))
