"""The training runner of a sweep trial: compose the Hydra training config with the
trial's overrides (compose API), train and evaluate in the trial's run directory."""

from __future__ import annotations

import logging

import optuna

from bevlab.config import compose_config
from bevlab.runs import RECORDS, Run

log = logging.getLogger(__name__)


def compose_train(overrides: list[str]):
    return compose_config("train", overrides)


def train_trial(trial: optuna.Trial, overrides: list[str], monitor: str | None) -> dict:
    """Train one configuration in the run store (``bevlab.runs``: ``<outputs>/runs/<run
    key>``, where ``bevlab-train`` and the report train it too); a configuration already
    trained there (by a study, the report or by hand), or exported to ``RECORDS`` (the
    records in the repository), is reused, an unfinished one resumed.
    With ``monitor``, report it after each validation to the trial
    (``PyTorchLightningPruningCallback``) so that the pruner can stop it early. The trial
    records the run's steps and training minutes (``step``, ``train_minutes``)."""
    from optuna_integration import PyTorchLightningPruningCallback

    from bevlab.jobs import train

    cfg = compose_train(overrides)
    run = Run.of(cfg, RECORDS)
    trial.set_user_attr("run_dir", str(run.path))
    callbacks = []
    where = run.finished_dir()
    if where is not None and where != run.path:  # only its exported record holds it
        log.info("[sweep] trial %d: reusing the run's record %s", trial.number, where)
        return record_budget(trial, run.metrics() or {})
    if run.problem() is None:
        log.info("[sweep] trial %d: reusing the finished run %s", trial.number, run.path)
    elif monitor:
        if cfg.trainer.get("curve_every", 0) <= 0:
            raise ValueError(
                "pruning needs intermediate values: set trainer.curve_every >= 1 (validation "
                "every n steps) in the sweep's overrides (or pruner.name: none)"
            )
        callbacks.append(PyTorchLightningPruningCallback(trial, monitor=monitor))
    return record_budget(trial, train(cfg, run.path, callbacks=callbacks))


def record_budget(trial: optuna.Trial, metrics: dict) -> dict:
    """Store what the trial's budget bought beside its value (user attributes ``step``,
    ``train_minutes``); returns ``metrics``."""
    trial.set_user_attr("step", metrics.get("step"))
    trial.set_user_attr("train_minutes", metrics.get("curve/train_minutes"))
    return metrics
