"""The Lightning Trainers of a job, from ``trainer.*``, ``logger`` and ``callbacks``.

``trainer.*`` holds Lightning's own ``Trainer`` arguments (every one is passed on; an
unknown key is refused by name) beside bevlab's keys (``BEVLAB_KEYS``); the arguments
bevlab derives from its own keys or the run directory (``OWNED``) are refused there with
the key to use instead. ``logger`` and ``callbacks`` are named blocks of ``_target_``
configs (several loggers at once: ``logger=[csv,wandb]``)."""

from __future__ import annotations

import inspect
import sys
from dataclasses import dataclass
from pathlib import Path

import lightning as L
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from bevlab.allocator import keep_freed_memory
from bevlab.jobs.branches import BranchCheckpoints, branch_steps
from bevlab.lit.callbacks import StepTimer, StopOnSigterm, Visualiser
from bevlab.lit.checkpointing import AtomicCheckpointIO, LastCheckpoint, SaveOnInterrupt
from bevlab.lit.curve import LearningCurve
from bevlab.lit.progress import LogPredictProgress, LogProgress

# bevlab's keys in trainer.*: they configure the run, not Lightning's Trainer
BEVLAB_KEYS = {
    "ckpt_every": "steps between checkpoints/last.ckpt",
    "progress_bar": "a Rich progress bar",
    "threads": "this process' CPU threads",
    "keep_freed_memory": "the allocator (bevlab.allocator)",
    "vis_every": "steps between the visualiser's figures",
    "curve_every": "steps between learning-curve validations",
    "on_nonfinite": "stop | skip a batch with a non-finite loss",
    "branches": "shorter budgets whose runs branch off this one (bevlab.jobs.branches)",
}
# Trainer arguments bevlab sets from its own keys or the run directory
OWNED = {
    "callbacks": "the callbacks config group (callbacks=...)",
    "logger": "the logger config group (logger=...)",
    "plugins": "bevlab's atomic checkpoint writer",
    "enable_checkpointing": "checkpoints/last.ckpt every trainer.ckpt_every steps",
    "default_root_dir": "the run directory",
    "enable_progress_bar": "trainer.progress_bar",
    "val_check_interval": "trainer.curve_every",
    "check_val_every_n_epoch": "trainer.curve_every",
    "limit_val_batches": "trainer.curve_every and data.curve_samples",
}
PLACEMENT = ("accelerator", "devices", "num_nodes", "strategy", "precision", "deterministic")


def lightning_args(trainer: DictConfig) -> dict:
    """``trainer.*`` without bevlab's keys: Lightning ``Trainer`` arguments, checked by
    name against its signature (ValueError naming the key)."""
    container = OmegaConf.to_container(trainer, resolve=True)
    assert isinstance(container, dict)
    args = {str(k): v for k, v in container.items() if k not in BEVLAB_KEYS}
    accepted = set(inspect.signature(L.Trainer.__init__).parameters) - {"self"}
    for key in args:
        if key in OWNED:
            raise ValueError(f"trainer.{key}: set by bevlab from {OWNED[key]}; use that instead")
        if key not in accepted:
            raise ValueError(
                f"trainer.{key}: not an argument of lightning.Trainer nor a bevlab key "
                f"({', '.join(sorted(BEVLAB_KEYS))}); see Lightning's Trainer API for the "
                f"others"
            )
    return args


def terminal() -> bool:
    """stdout is a terminal: Rich's progress bars; otherwise (a log file) log lines."""
    return sys.stdout.isatty()


def configure_process(trainer: DictConfig) -> None:
    """This process' CPU threads (``trainer.threads``) and allocator
    (``trainer.keep_freed_memory``: ``bevlab.allocator``); speed only, never results."""
    torch.set_num_threads(trainer.get("threads", torch.get_num_threads()))
    if trainer.get("keep_freed_memory", False):
        keep_freed_memory()


@dataclass
class Trainers:
    """How a job's Lightning Trainers are made, checked once (``of``): Lightning's
    arguments of ``trainer.*`` (``args``) and bevlab's keys, the ``logger`` and
    ``callbacks`` blocks, and the resolved config the loggers record. ``bev``: a BEV job
    (the visualiser, the learning curve), not a density field's."""

    args: dict
    trainer: DictConfig
    loggers: DictConfig | None
    callbacks: DictConfig | None
    hparams: dict
    bev: bool
    curve_samples: int | None  # None: the whole val split
    branches: dict[int, int]  # budget -> the step its branch starts from (jobs.branches)

    @classmethod
    def of(cls, cfg: DictConfig, mode: str) -> Trainers:
        """The Trainers of ``cfg``'s job in ``mode`` (``density``: no BEV callbacks)."""
        hparams = OmegaConf.to_container(cfg, resolve=True)
        assert isinstance(hparams, dict)
        return cls(
            args=lightning_args(cfg.trainer),
            trainer=cfg.trainer,
            loggers=cfg.get("logger"),
            callbacks=cfg.get("callbacks"),
            hparams=hparams,
            bev=mode != "density",
            curve_samples=cfg.data.get("curve_samples"),
            branches=branch_steps(cfg),
        )

    @property
    def max_steps(self) -> int:
        return int(self.trainer.max_steps)

    @property
    def spawned(self) -> bool:
        """The fit runs in spawned processes (``trainer.strategy=ddp_spawn``...): its
        weights and step come back through its checkpoint."""
        return "spawn" in str(self.args.get("strategy", ""))

    @property
    def placement(self) -> dict:
        """Where and how the Trainers run (accelerator, devices, nodes, strategy, precision,
        determinism): the same for fitting and evaluation."""
        return {k: self.args[k] for k in PLACEMENT if k in self.args}

    def learning_curve(self, run_dir: Path) -> LearningCurve | None:
        """The run's learning curve (``bevlab.lit.curve``): BEV jobs with
        ``trainer.curve_every`` > 0; None otherwise."""
        every = self.trainer.get("curve_every", 0)
        if not self.bev or not every:
            return None
        return LearningCurve(run_dir / "curve.json", every, self.curve_samples, self.max_steps)

    def build_loggers(self, run_dir: Path) -> list:
        """The loggers of the ``logger`` block (each a ``_target_``, saving into
        ``run_dir``), with the resolved config logged to each as hyperparameters."""
        loggers = [
            instantiate(node, save_dir=str(run_dir))
            for node in (self.loggers or {}).values()
            if node is not None
        ]
        for logger in loggers:
            logger.log_hyperparams(self.hparams)
        return loggers

    def fit(
        self,
        run_dir: Path,
        timer: StepTimer,
        callbacks: list | None = None,
        curve: LearningCurve | None = None,
    ) -> L.Trainer:
        """The fit's Trainer: every Lightning argument of ``trainer.*``;
        ``run_dir/checkpoints/last.ckpt`` every ``trainer.ckpt_every`` steps, when training
        ends and on SIGTERM / Ctrl-C; the step timer, the visualiser (BEV jobs), a progress
        bar (on a terminal; log lines of ``LogProgress`` otherwise), the configured loggers
        and callbacks and ``callbacks`` (e.g. a sweep's pruning); with a ``curve``,
        validation (of the datamodule's ``curve_set``) every ``curve.every`` steps; with
        ``trainer.branches``, the branches' starting checkpoints (``BranchCheckpoints``)."""
        last = run_dir / "checkpoints" / "last.ckpt"
        progress = bool(self.trainer.progress_bar)
        bar = progress and terminal()
        everything = [
            LastCheckpoint(last, self.trainer.ckpt_every),
            SaveOnInterrupt(last),
            timer,
            *(instantiate(n) for n in (self.callbacks or {}).values() if n is not None),
            *(callbacks or []),
            *([curve] if curve else []),
            *([BranchCheckpoints(last.parent, self.branches)] if self.branches else []),
        ]
        if self.bev:  # the visualiser draws BEV predictions
            everything.append(Visualiser(str(run_dir), self.trainer.get("vis_every", 0)))
        if progress:
            everything.append(L.pytorch.callbacks.RichProgressBar() if bar else LogProgress())
        return L.Trainer(
            **{
                "num_sanity_val_steps": 0,
                "log_every_n_steps": 10,
                "enable_model_summary": False,
                **self.args,
            },
            val_check_interval=curve.every if curve else None,
            check_val_every_n_epoch=None,
            limit_val_batches=1.0 if curve else 0,
            logger=self.build_loggers(run_dir) or False,
            callbacks=everything,
            enable_progress_bar=bar,
            enable_checkpointing=False,  # LastCheckpoint writes the run's one checkpoint
            default_root_dir=str(run_dir),
            plugins=[AtomicCheckpointIO()],
        )

    def eval(self, **kwargs) -> L.Trainer:
        """A Trainer that scores evaluation splits: the job's placement; no logger or
        checkpoint; callbacks: with ``trainer.progress_bar``, the progress bar (on a
        terminal; log lines elsewhere, ``LogPredictProgress``), and ``StopOnSigterm``;
        ``kwargs``: further arguments."""
        progress = bool(self.trainer.progress_bar)
        bar = progress and terminal()
        shown = [L.pytorch.callbacks.RichProgressBar() if bar else LogPredictProgress()]
        return L.Trainer(
            **self.placement,
            **kwargs,
            logger=False,
            callbacks=[StopOnSigterm(), *(shown if progress else [])],
            enable_progress_bar=bar,
            enable_checkpointing=False,
            enable_model_summary=False,
        )
