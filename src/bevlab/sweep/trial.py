"""The training runner of a sweep trial: compose the Hydra training config with the
trial's overrides (compose API), train and evaluate in the trial's run directory."""

from __future__ import annotations

import logging
from pathlib import Path

import optuna
from omegaconf import OmegaConf

from bevlab.config import check_same_run, compose_config, config_hash
from bevlab.results import BadMetrics, final_step, read_metrics

log = logging.getLogger(__name__)


def compose_train(overrides: list[str]):
    return compose_config("train", overrides)


def train_trial(trial: optuna.Trial, overrides: list[str], monitor: str | None) -> dict:
    """Train one configuration in ``<outputs>/sweep/runs/<config hash>``; a configuration
    already trained there (by this or another study) is reused, an unfinished one resumed.
    With ``monitor``, report it after each validation to the trial
    (``PyTorchLightningPruningCallback``) so that the pruner can stop it early."""
    from optuna_integration import PyTorchLightningPruningCallback

    from bevlab.jobs import train

    cfg = compose_train(overrides)
    run_dir = Path(cfg.paths.output_dir) / "sweep" / "runs" / config_hash(cfg)
    trial.set_user_attr("run_dir", str(run_dir))
    if (run_dir / "config.yaml").is_file():
        check_same_run(cfg, run_dir / "config.yaml")
        try:
            done = read_metrics(run_dir / "metrics.json", final_step(cfg))
            log.info("[sweep] trial %d: reusing the finished run %s", trial.number, run_dir)
            return done
        except FileNotFoundError:
            pass
        except BadMetrics as e:
            log.warning("[sweep] trial %d: %s: training it again", trial.number, e)
    callbacks = []
    if monitor:
        if cfg.trainer.get("curve_every", 0) <= 0:
            raise ValueError(
                "pruning needs intermediate values: set trainer.curve_every >= 1 (validation "
                "every n steps) in the sweep's overrides (or pruner.name: none)"
            )
        callbacks.append(PyTorchLightningPruningCallback(trial, monitor=monitor))
    run_dir.mkdir(parents=True, exist_ok=True)
    check_same_run(cfg, run_dir / "config.yaml")
    OmegaConf.save(cfg, run_dir / "config.yaml", resolve=True)
    return train(cfg, run_dir, callbacks=callbacks)
