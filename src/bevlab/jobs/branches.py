"""Branching cool-downs (Hägele et al. 2024): one long run yields the runs of shorter budgets.

A warm-up / stable / cool-down run whose warm-up is set in steps
(``optim.scheduler.warmup_steps`` of ``bevlab.lit.schedule.warmup_stable_decay``;
``+recipe=wsd_steps``) is the same at every budget until its cool-down starts: the same
rates, data order and random draws. So the stem, ``trainer.max_steps=L`` with
``trainer.branches=[N, ...]`` (each N < L), saves its whole checkpoint at each N's
cool-down start (``checkpoints/branch-<N>.ckpt``: ``BranchCheckpoints``) and, once it has
finished, each branch is the run of budget N in the run store (its own key, that of
``trainer.max_steps=N``) resumed from that checkpoint: what a separate N-step run computes
(tested to the last bit on the smoke job), for the cost of its cool-down. Its learning
curve and training minutes continue the stem's, as a resumed run's do.

``trainer.branches`` changes no result (``config.VOLATILE``): a branch is found by the
budget ladder (``bevlab.report.ladder``) as any run of its budget."""

from __future__ import annotations

import copy
import logging
from pathlib import Path

import lightning as L
from omegaconf import DictConfig, OmegaConf

from bevlab.formats.files import atomic_write_bytes
from bevlab.lit.schedule import cooldown_start
from bevlab.run_lock import hold_run_dir
from bevlab.runs import Run

log = logging.getLogger(__name__)

WSD = "bevlab.lit.schedule.warmup_stable_decay"


def branch_steps(cfg: DictConfig) -> dict[int, int]:
    """``trainer.branches``' budgets, each with the stem's step where its cool-down starts
    (where it branches off); ``{}`` without branches. ValueError naming the key when the
    job cannot branch: a recipe of stages, processes launched per rank (``ddp``), another
    schedule than ``warmup_stable_decay`` with ``warmup_steps``, a budget that is not below
    ``trainer.max_steps``, or one whose cool-down would start inside the warm-up."""
    budgets = list(cfg.trainer.get("branches") or [])
    if not budgets:
        return {}
    if cfg.get("stages"):
        raise ValueError(
            "trainer.branches: a recipe of stages cannot branch (its stages train in turn); "
            "branch a one-stage job"
        )
    strategy = str(cfg.trainer.get("strategy", "auto"))
    if strategy.startswith("ddp") and "spawn" not in strategy:
        raise ValueError(
            f"trainer.branches: under trainer.strategy={strategy} every launched process "
            "would start the branches; branch with one process (ddp_spawn, or one device)"
        )
    sched = cfg.optim.scheduler
    if sched.get("_target_") != WSD or sched.get("warmup_steps") is None:
        raise ValueError(
            "trainer.branches: a branch is the same run as a separate one only under "
            f"{WSD} with its warm-up in steps (optim.scheduler.warmup_steps; "
            f"+recipe=wsd_steps); got optim.scheduler._target_={sched.get('_target_')}, "
            f"warmup_steps={sched.get('warmup_steps')}"
        )
    total, warm = int(cfg.trainer.max_steps), int(sched.warmup_steps)
    decay = float(sched.get("decay_fraction", 0.2))
    steps = {}
    for n in budgets:
        if not isinstance(n, int) or not 0 < n < total:
            raise ValueError(
                f"trainer.branches: expected budgets (integers) below trainer.max_steps="
                f"{total}, got {n!r}"
            )
        start = cooldown_start(n, decay)
        if start < warm:
            raise ValueError(
                f"trainer.branches: the {n}-step branch would cool down from step {start}, "
                f"inside the {warm}-step warm-up (optim.scheduler.warmup_steps)"
            )
        steps[n] = start
    return dict(sorted(steps.items()))


def branch_checkpoint(stem_dir: Path, budget: int) -> Path:
    """Where the stem in ``stem_dir`` saves the ``budget``-step branch's starting point."""
    return Path(stem_dir) / "checkpoints" / f"branch-{budget}.ckpt"


def branch_config(cfg: DictConfig, budget: int) -> DictConfig:
    """The stem's config at ``trainer.max_steps=budget``, branching no further."""
    c = copy.deepcopy(cfg)
    OmegaConf.update(c, "trainer.max_steps", budget)
    OmegaConf.update(c, "trainer.branches", [], force_add=True)
    return c


def seed_branch(stem_dir: Path, budget: int, branch: Run) -> None:
    """Put the stem's ``branch-<budget>.ckpt`` in ``branch``'s directory as its
    ``last.ckpt``, and the stem's ``curve.json`` beside it (a validation at the branch step
    ran after the checkpoint was saved: the resumed curve keeps that point from the file,
    ``LearningCurve``), so that training the branch resumes there; unless the branch has a
    checkpoint of its own (interrupted or finished: it resumes from that, or is reused). A
    warning when the stem has no such checkpoint (it finished before it was asked to
    branch: the branch then trains from step 0, the same run at its full cost)."""
    source = branch_checkpoint(stem_dir, budget)
    last = branch.path / "checkpoints" / "last.ckpt"
    with hold_run_dir(branch.path):
        if last.is_file():
            return
        if not source.is_file():
            log.warning(
                "%s: missing (the stem trained without trainer.branches=[%d]); the %d-step "
                "run trains from step 0",
                source,
                budget,
                budget,
            )
            return
        curve = Path(stem_dir) / "curve.json"
        for src, dst in ((curve, branch.path / "curve.json"), (source, last)):
            if src.is_file():  # the checkpoint last: a copy cut short seeds nothing
                atomic_write_bytes(dst, src.read_bytes())
    log.info("%s: the %d-step branch resumes from the stem", branch.path, budget)


class BranchCheckpoints(L.Callback):
    """The stem's side: save the whole checkpoint (what a resume needs) as
    ``<folder>/branch-<N>.ckpt`` after step ``steps[N]`` (``branch_steps``)."""

    def __init__(self, folder: Path, steps: dict[int, int]):
        super().__init__()
        self.folder, self.steps = Path(folder), dict(steps)

    def on_train_batch_end(self, trainer: L.Trainer, *args) -> None:
        for budget, step in self.steps.items():
            if trainer.global_step == step:
                trainer.save_checkpoint(self.folder / f"branch-{budget}.ckpt", weights_only=False)
