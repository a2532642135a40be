"""Checks of a job that fail before or instead of wasted work, each naming the config key
and what was expected: the config (``check_job``: the job built without data), the
training split (``check_training_split``) and the finished fit (``check_trained``)."""

from __future__ import annotations

import re
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from bevlab.config import CONF_DIR, check_integer
from bevlab.data.datamodule import MODES
from bevlab.jobs.job import Job, build_job

# what the class weights are counted on (loss.count_on; bevlab.jobs.fit.training_targets)
COUNT_ON = ("pv", "rendered")


def check_job(cfg: DictConfig, *, untrained: bool = False, network: bool = True) -> Job:
    """The job of ``cfg`` built without data (nothing generated, prepared or read), after
    the checks of values no component checks, each naming the config key and what was
    expected; ``untrained`` (a recipe's stage) and ``network``: as in ``build_job``."""
    if cfg.mode not in MODES:
        raise ValueError(f"mode: expected one of {MODES}, got '{cfg.mode}'")
    if cfg.model.get("baseline") is not None:
        group = str(cfg.model.baseline).lower()  # IPM: conf/model/ipm.yaml
        raise ValueError(
            f"model={group}: a non-learned baseline has nothing to train; "
            f"evaluate it with 'bevlab-eval model={group}'"
        )
    check_net_keys(cfg)
    # the datamodule checks its own (data.batch_size, num_workers, max_val_samples,
    # curve_samples, the targets, the label fraction) when build_job builds it
    for key, least in (("trainer.max_steps", 1), ("trainer.ckpt_every", 1), ("seed", 0)):
        check_integer(key, OmegaConf.select(cfg, key), least)
    lr = OmegaConf.select(cfg, "optim.optimizer.lr")
    if lr is not None and (isinstance(lr, bool) or not isinstance(lr, (int, float)) or lr <= 0):
        raise ValueError(f"optim.optimizer.lr: expected a learning rate > 0, got {lr!r}")
    for key, allowed in (
        ("data.on_error", ("stop", "skip")),
        ("trainer.on_nonfinite", ("stop", "skip")),
        ("loss.count_on", COUNT_ON),
    ):
        value = OmegaConf.select(cfg, key, default=allowed[0])  # unset: the default
        if value not in allowed:
            raise ValueError(f"{key}: expected one of {allowed}, got '{value}'")
    if cfg.mode == "density":
        if cfg.get("field") is None:
            raise ValueError("mode=density needs a density field config (+field=bts)")
        if all(o == 0 for o in cfg.ablation.targets.offsets):
            raise ValueError(
                f"mode=density: ablation.offsets {list(cfg.ablation.targets.offsets)} has no "
                f"frame other than the reference to reconstruct it from"
            )
        return build_job(cfg, untrained=untrained, network=network)
    if not cfg.get("loss", {}).get("terms"):
        raise ValueError(
            f"loss.terms: dataset '{cfg.dataset.name}' has no loss of its own "
            f"(conf/loss/{cfg.dataset.name}.yaml); choose one: loss=balanced_bce (multilabel "
            f"labels) | loss=weighted_ce | loss=skyeye_ce (multiclass)"
        )
    job = build_job(cfg, untrained=untrained, network=network)
    assert job.loss_terms is not None
    for name, term in job.loss_terms.items():
        kind = getattr(term, "multilabel", None)
        if kind is not None and kind != job.space.multilabel:
            labels = "multilabel" if job.space.multilabel else "multiclass"
            raise ValueError(
                f"loss.terms.{name}: {type(term).__name__} is a "
                f"{'multilabel' if kind else 'multiclass'} loss, but dataset "
                f"'{cfg.dataset.name}' has {labels} labels (use its own loss: drop the "
                f"loss= override)"
            )
    return job


def check_net_keys(cfg: DictConfig) -> None:
    """Every ``net`` key is one of the profile's widths (``conf/profile/<name>.yaml``'s
    ``net``) or is read by the model config (an interpolation of ``net.<key>`` in
    ``cfg.model``), so a ``+net=<candidate>`` or ``net.<key>=`` that the chosen model would
    ignore (``+net=skyeye_z4`` on Simple-BEV) is an error naming the key, not a silent
    copy of the model's own run. A profile from outside ``conf/`` is not checked (its
    widths are not known)."""
    profile = CONF_DIR / "profile" / f"{OmegaConf.select(cfg, 'profile.name')}.yaml"
    if not profile.is_file():
        return
    widths = set(OmegaConf.select(OmegaConf.load(profile), "net") or {})
    read = set(re.findall(r"\bnet\.(\w+)", OmegaConf.to_yaml(cfg.model)))  # unresolved
    unread = sorted(set(cfg.get("net") or {}) - widths - read)
    if unread:
        raise ValueError(
            f"net.{unread[0]}: the chosen model config does not read it (it reads "
            f"{', '.join(f'net.{k}' for k in sorted(read))}): a +net= group of another "
            f"model (see its conf/net/*.yaml) or a misspelt key"
        )


def check_training_split(job: Job) -> None:
    """The training split holds at least one whole batch (batches are full: drop_last),
    else no step would run; checked once the split is known, before fitting."""
    dm = job.datamodule
    n, batch_size = len(dm.train_set), dm.batch_size
    if n < batch_size:
        labelled = (
            ""
            if job.mode in ("rendbev", "density")
            else (f" labelled (ablation.label_fraction={dm.fraction})")
        )
        raise ValueError(
            f"data.batch_size: {batch_size} is more than the {n}{labelled} training "
            f"samples of dataset '{job.cfg.dataset.name}': no training step would run; lower "
            f"data.batch_size to at most {n}"
        )


def check_trained(step: int, max_steps: int, run_dir: Path) -> None:
    """A fit that ended before ``trainer.max_steps`` (and was not interrupted) is a
    RuntimeError: nothing untrained is evaluated or reported."""
    if step < max_steps:
        raise RuntimeError(
            f"{run_dir}: training stopped at step {step} of trainer.max_steps="
            f"{max_steps}; no metrics written"
        )
