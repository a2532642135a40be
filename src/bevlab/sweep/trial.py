"""The training runner of a sweep trial: compose the Hydra training config with the
trial's overrides (compose API), train and evaluate in the trial's run directory."""

from __future__ import annotations

from pathlib import Path

import optuna
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from bevlab.config import CONF_DIR, check_same_run, register_resolvers


def compose_train(overrides: list[str]):
    register_resolvers()
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF_DIR)):
        return compose("train", overrides=list(overrides))


def train_trial(
    trial: optuna.Trial, overrides: list[str], run_dir: Path, monitor: str | None
) -> dict:
    """Train one configuration; with ``monitor``, report it after each validation to the
    trial (``PyTorchLightningPruningCallback``) so that the pruner can stop it early."""
    from optuna_integration import PyTorchLightningPruningCallback

    from bevlab.run import train

    cfg = compose_train(overrides)
    callbacks = []
    if monitor:
        if cfg.trainer.val_every_n_epochs <= 0:
            raise ValueError(
                "pruning needs intermediate values: set trainer.val_every_n_epochs >= 1 in the "
                "sweep's overrides (or pruner.name: none)"
            )
        callbacks.append(PyTorchLightningPruningCallback(trial, monitor=monitor))
    run_dir.mkdir(parents=True, exist_ok=True)
    check_same_run(cfg, run_dir / "config.yaml")
    OmegaConf.save(cfg, run_dir / "config.yaml", resolve=True)
    return train(cfg, run_dir, callbacks=callbacks)
