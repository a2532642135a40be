"""Checks of a job that fail before or instead of wasted work, each naming the config key
and what was expected: the config (``check_job``, before anything is generated or built),
the training split (``check_training_split``) and the finished fit (``check_trained``)."""

from __future__ import annotations

from pathlib import Path

from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from bevlab.data.datamodule import MODES, BEVDataModule
from bevlab.data.synthetic import TargetConfig, check_label_fraction
from bevlab.jobs.build import build_loss_terms, build_optimiser, build_renderer, motion_setup
from bevlab.jobs.trainers import lightning_args

# what the class weights are counted on (loss.count_on; bevlab.jobs.fit.training_targets)
COUNT_ON = ("pv", "rendered")


def check_job(cfg: DictConfig) -> None:
    """Fail before any work (no dataset generated, no model built) on impossible values,
    naming the config key and what was expected."""
    if cfg.mode not in MODES:
        raise ValueError(f"mode: expected one of {MODES}, got '{cfg.mode}'")
    if cfg.model.get("baseline") is not None:
        group = str(cfg.model.baseline).lower()  # IPM: conf/model/ipm.yaml
        raise ValueError(
            f"model={group}: a non-learned baseline has nothing to train; "
            f"evaluate it with 'bevlab-eval model={group}'"
        )
    for key in ("trainer.max_steps", "trainer.ckpt_every", "data.batch_size"):
        value = OmegaConf.select(cfg, key)
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise ValueError(f"{key}: expected an integer >= 1, got {value!r}")
    lightning_args(cfg)
    build_optimiser(cfg)
    TargetConfig(**OmegaConf.to_container(cfg.ablation.targets, resolve=True))
    check_label_fraction(cfg.ablation.label_fraction)
    names = list(cfg.dataset.class_names)
    for c in cfg.dataset.object_classes:
        if c not in names:
            raise ValueError(
                f"dataset.object_classes: unknown class '{c}'; expected one of {names}"
            )
    for key, allowed in (
        ("data.on_error", ("stop", "skip")),
        ("trainer.on_nonfinite", ("stop", "skip")),
        ("loss.count_on", COUNT_ON),
    ):
        value = OmegaConf.select(cfg, key, default=allowed[0])  # unset: the default
        if value not in allowed:
            raise ValueError(f"{key}: expected one of {allowed}, got '{value}'")
    if not cfg.get("loss", {}).get("terms"):
        raise ValueError(
            f"loss.terms: dataset '{cfg.dataset.name}' has no loss of its own "
            f"(conf/loss/{cfg.dataset.name}.yaml); choose one: loss=balanced_bce (multilabel "
            f"labels) | loss=weighted_ce | loss=skyeye_ce (multiclass)"
        )
    for name, term in build_loss_terms(cfg).items():
        kind = getattr(term, "multilabel", None)
        if kind is not None and kind != cfg.dataset.multilabel:
            labels = "multilabel" if cfg.dataset.multilabel else "multiclass"
            raise ValueError(
                f"loss.terms.{name}: {type(term).__name__} is a "
                f"{'multilabel' if kind else 'multiclass'} loss, but dataset "
                f"'{cfg.dataset.name}' has {labels} labels (use its own loss: drop the "
                f"loss= override)"
            )
    if cfg.mode == "rendbev":
        build_renderer(cfg)
        motion_setup(cfg)
    if cfg.mode == "density":
        if cfg.get("field") is None:
            raise ValueError("mode=density needs a density field config (+field=bts)")
        if all(o == 0 for o in cfg.ablation.targets.offsets):
            raise ValueError(
                f"mode=density: ablation.offsets {list(cfg.ablation.targets.offsets)} has no "
                f"frame other than the reference to reconstruct it from"
            )
        instantiate(cfg.field.model)


def check_training_split(cfg: DictConfig, dm: BEVDataModule) -> None:
    """The training split holds at least one whole batch (batches are full: drop_last),
    else no step would run; checked once the split is known, before the model is built."""
    n = len(dm.train_set)
    if n < cfg.data.batch_size:
        labelled = (
            ""
            if cfg.mode in ("rendbev", "density")
            else (f" labelled (ablation.label_fraction={cfg.ablation.label_fraction})")
        )
        raise ValueError(
            f"data.batch_size: {cfg.data.batch_size} is more than the {n}{labelled} training "
            f"samples of dataset '{cfg.dataset.name}': no training step would run; lower "
            f"data.batch_size to at most {n}"
        )


def check_trained(step: int, cfg: DictConfig, run_dir: Path) -> None:
    """A fit that ended before ``trainer.max_steps`` (and was not interrupted) is a
    RuntimeError: nothing untrained is evaluated or reported."""
    if step < cfg.trainer.max_steps:
        raise RuntimeError(
            f"{run_dir}: training stopped at step {step} of trainer.max_steps="
            f"{cfg.trainer.max_steps}; no metrics written"
        )
