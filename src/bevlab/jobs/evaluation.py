"""Scoring through Lightning's predict loop on the job's placement: a split's IoU of the
model and the two label-free baselines (``bevlab.lit.evaluation``), the model seen from
other viewpoints, a density field's depth errors, and ``bevlab-eval``'s job."""

from __future__ import annotations

import copy
import json
import tempfile
import warnings
from pathlib import Path

import lightning as L
import torch
from omegaconf import DictConfig

from bevlab.data.datamodule import BEVDataModule, bev_grid, build_datamodule
from bevlab.jobs.build import build_eval_task
from bevlab.jobs.records import write_json
from bevlab.jobs.summary import print_iou_table
from bevlab.jobs.trainers import eval_trainer
from bevlab.lit.density_task import DensityFieldTask
from bevlab.lit.evaluation import MethodPredictions, SplitEvaluation, read_results
from bevlab.lit.task import BEVTask
from bevlab.models.baselines import LabelFreeBaselines


def run_predict(cfg: DictConfig, module: L.LightningModule, loader) -> None:
    """``module``'s predict loop over ``loader`` on ``eval_trainer``: where evaluation
    modules accumulate and write their scores (their ``predict_step`` returns nothing)."""
    before = torch.multiprocessing.get_sharing_strategy()
    if "spawn" in str(cfg.trainer.get("strategy", "")):
        # a spawned fit already shared the datasets' tensors by file descriptor; sharing
        # them so again fails in the children ("unable to resize file"), by file does not
        torch.multiprocessing.set_sharing_strategy("file_system")
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "predict returned None")
            eval_trainer(cfg).predict(module, dataloaders=loader, return_predictions=False)
    finally:
        torch.multiprocessing.set_sharing_strategy(before)


def label_free_baselines(cfg: DictConfig) -> LabelFreeBaselines:
    """IPM and depth unprojection on the dataset's grid and classes (``eval.unproj_coarse``)."""
    C, ml = len(cfg.dataset.class_names), cfg.dataset.multilabel
    return LabelFreeBaselines(bev_grid(cfg), C, ml, cfg.eval.unproj_coarse)


def predict(
    cfg: DictConfig, dm: BEVDataModule, task: BEVTask | None, split: str = "val", batches: int = 1
) -> tuple[list[dict], list[dict[str, torch.Tensor]]]:
    """The first ``batches`` batches of a split and, for each, the BEV logits of the model
    (``model``, if any) and of the baselines, predicted in Lightning's predict loop on the
    job's placement (the figures' predictions are what ``evaluate`` scores)."""
    model = copy.deepcopy(task.model) if task else None
    out = eval_trainer(cfg, limit_predict_batches=batches).predict(
        MethodPredictions(model, label_free_baselines(cfg)), dataloaders=dm.split_dataloader(split)
    )
    return [b for b, _ in out], [p for _, p in out]


def evaluate(
    cfg: DictConfig, dm: BEVDataModule, task: BEVTask | None, split: str = "val"
) -> dict[str, dict]:
    """IoU of the model (if any) and of the two label-free baselines on a split: per
    method ``iou``, ``miou``, ``miou_present`` (``MaskedIoU``) and ``sequences``, the
    counts per sequence (``SequenceCounts``)."""
    C, ml = len(cfg.dataset.class_names), cfg.dataset.multilabel
    baselines = label_free_baselines(cfg)
    with tempfile.TemporaryDirectory(prefix="bevlab-eval-") as tmp:
        out = Path(tmp) / "results.json"
        # a copy: the predict loop moves its module to the devices and into eval mode
        model = copy.deepcopy(task.model) if task else None
        evaluation = SplitEvaluation(model, baselines, C, ml, out, split)
        run_predict(cfg, evaluation, dm.split_dataloader(split))
        return read_results(evaluation)


def flat_metrics(
    res: dict, class_names: list[str], object_classes: list[str], prefix: str
) -> dict[str, float]:
    """One method's result as ``<prefix>/mIoU``, ``mIoU_present``, ``mIoU_objects`` and
    ``IoU/<class>``."""
    iou = res["iou"]
    obj = [class_names.index(c) for c in object_classes]
    out = {
        f"{prefix}/mIoU": float(res["miou"]),
        f"{prefix}/mIoU_present": float(res["miou_present"]),
        f"{prefix}/mIoU_objects": float(iou[obj].mean()) if obj else 0.0,
    }
    out.update({f"{prefix}/IoU/{c}": float(v) for c, v in zip(class_names, iou)})
    return out


def split_metrics(cfg: DictConfig, res: dict[str, dict], prefix: str) -> dict[str, float]:
    """``evaluate``'s result as flat metrics: the model under ``prefix``, each baseline
    under ``baseline/<name>``."""
    names, objs = list(cfg.dataset.class_names), list(cfg.dataset.object_classes)
    out: dict[str, float] = {}
    for k, r in res.items():
        out.update(flat_metrics(r, names, objs, prefix if k == "model" else f"baseline/{k}"))
    return out


def sequence_counts(res: dict[str, dict], names: list[str], model_prefix: str) -> dict:
    """``counts.json``'s content of ``evaluate``'s result: the model's counts under
    ``model_prefix``, each baseline's under ``baseline/<name>``."""
    return {
        (model_prefix if k == "model" else f"baseline/{k}"): r["sequences"].as_json(names)
        for k, r in res.items()
    }


def evaluate_viewpoints(cfg: DictConfig, task: BEVTask) -> tuple[dict[str, float], dict]:
    """The model on the val split seen from each rig of ``eval.viewpoints`` (Tables 4.2-4.4:
    the same towns, another camera mounting): ``viewpoint/<rig>/mIoU``, ... and the
    per-sequence counts under ``viewpoint/<rig>``."""
    names, objs = list(cfg.dataset.class_names), list(cfg.dataset.object_classes)
    out, counts = {}, {}
    for rig in cfg.eval.get("viewpoints") or []:
        dm = build_datamodule(cfg, "supervised", rig=rig)
        dm.prepare_data()
        dm.setup("validate")
        res = evaluate(cfg, dm, task, "val")
        out.update(flat_metrics(res["model"], names, objs, f"viewpoint/{rig}"))
        counts[f"viewpoint/{rig}"] = res["model"]["sequences"].as_json(names)
    return out, counts


def evaluate_bev(cfg: DictConfig, dm: BEVDataModule, task: BEVTask, run_dir: Path) -> dict:
    """A trained BEV task on val and on ``eval.viewpoints``, with the baselines: its flat
    metrics (``val/...``, ``baseline/...``, ``viewpoint/...``); writes ``counts.json``."""
    res = evaluate(cfg, dm, task, "val")
    counts = sequence_counts(res, list(cfg.dataset.class_names), "val")
    metrics = split_metrics(cfg, res, "val")
    viewpoints, viewpoint_counts = evaluate_viewpoints(cfg, task)
    metrics.update(viewpoints)
    counts.update(viewpoint_counts)
    write_json(run_dir / "counts.json", counts)  # before metrics.json: that marks the run done
    return metrics


def evaluate_density(cfg: DictConfig, dm: BEVDataModule, task: DensityFieldTask) -> dict:
    """A trained density field's rendered depth against the val split's reference depth:
    ``val/depth/abs_rel``, ``rmse``, ``delta1``."""
    with tempfile.TemporaryDirectory(prefix="bevlab-eval-") as tmp:
        task.predict_out = Path(tmp) / "depth.json"
        run_predict(cfg, task, dm.split_dataloader("val"))
        depth = task.predict_results
        if depth is None:  # scored in spawned processes: rank 0 wrote them
            depth = json.loads(task.predict_out.read_text())
    task.predict_out = task.predict_results = None
    return depth


def evaluate_job(cfg: DictConfig, run_dir: Path) -> dict:
    """bevlab-eval: a checkpoint (``ckpt_path``) or a baseline (``model=ipm``) on a split;
    writes ``counts.json`` and ``metrics.json``, prints the table."""
    task = None
    if cfg.model.get("baseline") is None:
        if not cfg.get("ckpt_path"):
            raise ValueError(
                "eval: give ckpt_path=<checkpoint> or a baseline (model=ipm | model=depth_unprojection)"
            )
        if not Path(cfg.ckpt_path).is_file():
            what = "a directory" if Path(cfg.ckpt_path).is_dir() else "missing"
            raise FileNotFoundError(
                f"ckpt_path: {cfg.ckpt_path} is {what}; expected a checkpoint file "
                f"(e.g. <run directory>/checkpoints/last.ckpt)"
            )
        task = build_eval_task(cfg, cfg.ckpt_path)
    dm = build_datamodule(cfg, "supervised")
    dm.prepare_data()
    dm.setup("validate")
    res = evaluate(cfg, dm, task, cfg.split)
    if task is None:
        res = {cfg.model.baseline: res[cfg.model.baseline]}
    metrics = split_metrics(cfg, res, cfg.split)
    write_json(
        run_dir / "counts.json", sequence_counts(res, list(cfg.dataset.class_names), cfg.split)
    )
    write_json(run_dir / "metrics.json", metrics)
    print_iou_table(
        metrics, list(cfg.dataset.class_names), cfg.split, f"{cfg.split} IoU ({cfg.dataset.name})"
    )
    return metrics
