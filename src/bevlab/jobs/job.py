"""A job built once from its composed config (``build_job``): its label space, datamodule
(and one per evaluation viewpoint), rendering supervision, loss terms, task, label-free
baselines and Trainers. Fitting, evaluation, summaries, the audit, the bench and the
sweeps take the job, not the config; ``check_job`` (``bevlab.jobs.checks``) is this build
without data."""

from __future__ import annotations

from dataclasses import dataclass, field

import lightning as L
from omegaconf import DictConfig

from bevlab.data.datamodule import MODES, BEVDataModule, build_datamodule
from bevlab.data.label_space import LabelSpace
from bevlab.jobs.build import (
    build_density_task,
    build_loss_terms,
    build_model,
    build_supervision,
    build_task,
)
from bevlab.jobs.trainers import Trainers
from bevlab.lit.density_task import DensityFieldTask
from bevlab.lit.supervision import RenderingSupervision
from bevlab.lit.task import BEVTask
from bevlab.losses.weighted import LossTerms
from bevlab.models.baselines import LabelFreeBaselines


@dataclass
class Job:
    """One job's components. ``cfg``: the resolved config it was built from (what the run
    records); ``mode``: rendbev | density | supervised | finetune, or ``eval`` (scoring
    weights or a baseline: supervised data, no losses); ``task``: None for a baseline or
    a job built without its network (the audit); ``supervision``: RendBEV's alone."""

    cfg: DictConfig
    mode: str
    space: LabelSpace
    datamodule: BEVDataModule
    baselines: LabelFreeBaselines
    trainers: Trainers
    task: BEVTask | DensityFieldTask | None = None
    supervision: RenderingSupervision | None = None
    loss_terms: LossTerms | None = None
    viewpoints: dict[str, BEVDataModule] = field(default_factory=dict)

    @property
    def name(self) -> str:
        """``<dataset>, <mode>``: how summaries and errors name the job."""
        return f"{self.cfg.dataset.name}, {self.mode}"

    @property
    def bev_task(self) -> BEVTask:
        """The BEV task (TypeError for a density field's job or one without a network)."""
        if not isinstance(self.task, BEVTask):
            raise TypeError(f"job ({self.name}) has no BEV task")
        return self.task


def build_job(
    cfg: DictConfig,
    mode: str | None = None,
    *,
    weights: str | None = None,
    network: bool = True,
    untrained: bool = False,
) -> Job:
    """The job of ``cfg`` in ``mode`` (default ``cfg.mode``), nothing prepared or read
    yet: seeded with ``cfg.seed`` first (the network's initial weights), then the network,
    the loss terms, the supervision (rendbev) and the task; ``weights`` (a BEV task's
    checkpoint; ``init_ckpt`` in mode finetune) loaded into the network; ``network=False``:
    no network nor task (the audit renders truth and free logits); ``untrained``: no
    weights loaded (a recipe's stage checked before the stage it starts from trained).
    Mode ``eval`` builds only the network, and only to hold ``weights`` (without them:
    the baselines alone)."""
    mode = mode or cfg.mode
    if mode not in (*MODES, "eval"):
        raise ValueError(f"mode: expected one of {MODES}, got '{mode}'")
    L.seed_everything(cfg.seed, workers=True)
    space = LabelSpace.of(cfg.dataset)

    def datamodule(data_mode: str, rig: str | None = None) -> BEVDataModule:
        return build_datamodule(
            cfg.dataset, cfg.data, cfg.ablation,
            mode=data_mode, grid=space.grid, seed=cfg.seed, rig=rig,
        )  # fmt: skip

    job = Job(
        cfg=cfg,
        mode=mode,
        space=space,
        datamodule=datamodule("supervised" if mode == "eval" else mode),
        baselines=LabelFreeBaselines(
            space.grid, space.num_classes, space.multilabel, cfg.eval.unproj_coarse
        ),
        trainers=Trainers.of(cfg, mode),
        viewpoints={rig: datamodule("supervised", rig) for rig in cfg.eval.get("viewpoints") or []},
    )
    if mode == "density":
        job.task = build_density_task(cfg.field, cfg.optim, cfg.trainer.max_steps)
        return job
    if mode == "eval":
        if weights:
            job.task = BEVTask(model=build_model(cfg.model, space), space=space)
    else:
        model = build_model(cfg.model, space) if network else None
        job.loss_terms = build_loss_terms(cfg.loss, space)
        job.supervision = build_supervision(cfg, space) if mode == "rendbev" else None
        if model is not None:
            job.task = build_task(cfg, space, mode, model, job.supervision, job.loss_terms)
        weights = weights or (cfg.get("init_ckpt") if mode == "finetune" else None)
        if mode == "finetune" and not weights and not untrained:
            raise ValueError(
                "mode=finetune needs init_ckpt (a RendBEV or supervised checkpoint path)"
            )
    if weights and job.task is not None and not untrained:
        job.bev_task.load_model_weights(weights)
    return job
