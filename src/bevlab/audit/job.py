"""One audit: a training config's rendering supervision measured on samples of a split.

``run_audit(cfg, out_dir)`` reads ``cfg.audit`` (conf/audit.yaml) and the training config
around it (a recipe's RendBEV stage); see ``bevlab.audit`` for what is measured. Every
sample is read with the training targets (offsets, depth, pose noise, PV source) and its
BEV labels; the PV ground truth and the true geometry come from a second reading of the
same samples where the dataset has them.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from rich.progress import Progress
from torch.utils.data import DataLoader

from bevlab.audit.agreement import (
    AgreementCounts,
    class_mask,
    id_onehot,
    positives,
    target_classes,
    truth_logits,
)
from bevlab.audit.coverage import labelled_pixels, observed_cells, true_cells, used_pixels
from bevlab.audit.landing import LandingCounts, cell_values, target_points
from bevlab.audit.optimum import fit_free_logits
from bevlab.config import check_integer
from bevlab.data.collate import collate
from bevlab.data.frames import TargetConfig
from bevlab.jobs import Job, check_job, estimate_class_weights, shared_checkpoint, stage_config
from bevlab.metrics import MaskedIoU
from bevlab.models.baselines import LabelFreeBaselines
from bevlab.world.schemes import IGNORE

BINS = ("near", "far")
PV_TRUTH = ("synthetic", "vssim", "kitti360")  # dataset kinds with PV ground truth
TRUE_GEOMETRY = ("synthetic", "vssim")  # ... and with true depth of every target frame


def rendering_stage(cfg: DictConfig) -> DictConfig:
    """The config whose rendering supervision is audited: ``cfg`` itself, or the RendBEV
    stage of a recipe (its density field taken from the recipe's field stage), checked."""
    if "stages" not in cfg:
        stage = cfg
    else:
        found = [(n, o) for n, o in cfg.stages.items() if o.get("mode") == "rendbev"]
        if not found:
            raise ValueError(
                f"experiment '{cfg.experiment}': no stage with mode=rendbev in stages "
                f"{list(cfg.stages)}; the audit measures rendering supervision"
            )
        stage = stage_config(cfg, found[0][1])
        fields = [o for o in cfg.stages.values() if o.get("mode") == "density"]
        if fields and OmegaConf.select(stage, "renderer.density.checkpoint") is None:
            field = stage_config(cfg, fields[0])
            field.pop("audit", None)  # the training's config, without the audit's block
            ckpt = shared_checkpoint(field)
            if not ckpt.is_file():
                raise ValueError(
                    f"renderer.density.checkpoint: the recipe's density field is not trained "
                    f"yet ({ckpt} is missing); train it with 'bevlab-train "
                    f"+experiment={cfg.experiment}' or give a mode=density checkpoint"
                )
            OmegaConf.update(stage, "renderer.density.checkpoint", str(ckpt))
    if stage.mode != "rendbev":
        raise ValueError(
            f"mode: the audit measures rendering supervision (mode=rendbev), got '{stage.mode}'"
        )
    return stage


def _spread(index: list, n: int) -> list:
    """``n`` entries evenly spread over ``index`` (all of them if it has fewer)."""
    if n >= len(index):
        return list(index)
    step = len(index) / n
    return [index[int(i * step)] for i in range(n)]


def _shares(part: torch.Tensor, whole: torch.Tensor) -> list[float]:
    """part / whole per class (C,), NaN where the whole is 0."""
    return [float(p / w) if w > 0 else float("nan") for p, w in zip(part, whole)]


def _mean(values: list[float]) -> float | None:
    kept = [v for v in values if not math.isnan(v)]
    return sum(kept) / len(kept) if kept else None


def run_audit(cfg: DictConfig, out_dir: Path, progress: bool = True) -> dict:
    """The audit of ``cfg``'s rendering supervision (``bevlab.audit``) as a dict (the
    content of audit.json); the class weights the loss uses are saved in ``out_dir``."""
    a = cfg.audit
    for key, least in (("samples", 1), ("optimum_samples", 1), ("optimum_steps", 0)):
        check_integer(f"audit.{key}", a[key], least)
    stage = rendering_stage(cfg)
    job = check_job(stage, network=False)
    supervision = job.supervision
    assert supervision is not None
    kind, space = stage.dataset.kind, job.space
    ml, names, objects, layout = (
        space.multilabel,
        list(space.class_names),
        space.objects,
        space.layout,
    )
    C, grid = space.num_classes, space.grid
    out_dir.mkdir(parents=True, exist_ok=True)

    dm = job.datamodule
    dm.prepare_data()
    targets = dm.targets
    training = dm.make_split(a.split, targets, train=False)
    if not getattr(training, "with_targets", True):
        raise ValueError(
            f"dataset '{stage.dataset.name}': split '{a.split}' has no rendering inputs "
            f"(depth and PV labels of target frames); prepare them first (README, Real datasets)"
        )
    refs = _spread(training.index, a.samples)
    readings = {"training": training.select(refs)}
    pv_truth_missing = None if kind in PV_TRUTH else f"dataset kind {kind} has no PV ground truth"
    if kind in PV_TRUTH:
        truth = dataclasses.replace(targets, pv_source="gt")
        try:
            readings["pv_truth"] = dm.make_split(a.split, truth, train=False).select(refs)
        except FileNotFoundError as e:  # e.g. KITTI-360's PV truth covers its train drives only
            pv_truth_missing = str(e)
    if kind in TRUE_GEOMETRY:
        exact = dataclasses.replace(
            targets, depth_source="gt", pv_source="gt", depth_noise=0.0,
            pose_trans_sigma=0.0, pose_rot_sigma=0.0,
        )  # fmt: skip
        readings["geometry"] = dm.make_split(a.split, exact, train=False).select(refs)

    supervision.eval()
    dm.setup("fit")
    weights = estimate_class_weights(job, out_dir, count_on=stage.loss.get("count_on", "pv"))
    output, s = supervision.output, supervision.ray_stride

    def loader(ds) -> DataLoader:
        return DataLoader(ds, batch_size=a.batch_size, collate_fn=collate,
                          num_workers=stage.data.num_workers)  # fmt: skip

    agree = {k: AgreementCounts(C, BINS) for k in ("training", "pv_truth") if k in readings}
    labelled = torch.zeros(C, dtype=torch.float64)
    used = torch.zeros(C, dtype=torch.float64)
    observed = torch.zeros(C, dtype=torch.float64)
    cells = torch.zeros(C, dtype=torch.float64)
    landing = LandingCounts(objects, grid) if "geometry" in readings else None
    near_far = float(a.near_far_m) if a.near_far_m is not None else sum(grid.x) / 2
    n_opt = min(a.optimum_samples, len(refs))

    with Progress(disable=not progress, transient=True) as bar:
        samples = bar.add_task("audit: samples", total=len(refs))
        for batches in zip(*(loader(ds) for ds in readings.values())):
            b = dict(zip(readings, batches))
            tr = b["training"]
            truth = truth_logits(tr["bev_target"], ml, C)
            with torch.no_grad():
                px, target, valid = supervision.supervised_pixels(tr, truth)
            pred = positives(px.values, ml, output)
            v = class_mask(valid, C)
            pts = target_points(tr["tgt_depth"], tr["tgt_K"], tr["T_ref_tgt"], tr["T_bev_cam"])
            bin_of = (px.take(pts[:, :, ::s, ::s, 0]) >= near_far).long()
            if not ml:  # a pixel on an ignored cell (255) has no true class to agree with
                rc, inside = grid.metric_to_cell(pts[:, :, ::s, ::s, :2])
                known = cell_values(tr["bev_target"] != IGNORE, rc, inside)
                v = v & px.take(known)[None]
            agree["training"].update(pred, target_classes(target, ml, C), v, bin_of)
            if "pv_truth" in b:
                g = b["pv_truth"]
                sem = g["tgt_semantics"][..., ::s, ::s]
                t_gt = px.take(sem) if ml else id_onehot(px.take(sem), C, 0)
                ok = px.take(g["tgt_valid"][..., ::s, ::s])[None]
                agree["pv_truth"].update(pred, t_gt, v & ok, bin_of)
            labelled += labelled_pixels(
                tr["tgt_semantics"][..., ::s, ::s], tr["tgt_valid"][..., ::s, ::s], ml, C
            )
            used += used_pixels(target, valid, ml, C)
            seen = observed_cells(supervision, tr, tuple(truth.shape))
            true = true_cells(tr["bev_target"], tr["bev_valid"], ml, C)
            observed += (seen & true).sum((0, 2, 3)).double()
            cells += true.sum((0, 2, 3)).double()
            if landing is not None:
                g = b["geometry"]
                sem = g["tgt_semantics"]
                landing.update(
                    sem if ml else id_onehot(sem, C, 2),
                    g["tgt_valid"],
                    truth > 0,
                    pts,
                    tr["tgt_depth"],
                    target_points(g["tgt_depth"], g["tgt_K"], g["T_ref_tgt"], g["T_bev_cam"]),
                    g["tgt_depth"],
                )
            bar.advance(samples, len(tr["meta"]))

        optimum = _optimum(job, a, refs[:n_opt], loader, bar)

    scores = {k: {bn: c.scores(i) for i, bn in enumerate(BINS)} | {"all": c.scores()}
              for k, c in agree.items()}  # fmt: skip
    result = {
        "dataset": stage.dataset.name,
        "experiment": str(cfg.experiment),
        "profile": str(OmegaConf.select(cfg, "profile.name", default="")),
        "split": a.split,
        "samples": len(refs),
        "offsets": list(targets.offsets),
        "targets": dataclasses.asdict(targets),
        "renderer": str(stage.renderer._target_),
        "ray_stride": s,
        "near_far_m": near_far,
        "classes": names,
        "object_classes": [names[i] for i in objects],
        "loss_weights": weights,
        "agreement": scores,
        "pv_truth_missing": pv_truth_missing,
        "used_share": _shares(used, labelled),
        "target_pixels": labelled.tolist(),
        "observed_share": _shares(observed, cells),
        "true_cells": cells.tolist(),
        "landing": None if landing is None else {names[c]: d for c, d in landing.shares().items()},
        "optimum": optimum,
    }
    iou = scores["training"]["all"]["iou"]
    summary = {
        "layout_iou": _mean([iou[i] for i in layout]),
        "objects_iou": _mean([iou[i] for i in objects]),
        "optimum_miou": optimum["methods"]["optimum"]["miou"],
        "optimum_objects_miou": optimum["methods"]["optimum"]["objects_miou"],
        "optimum_layout_miou": optimum["methods"]["optimum"]["layout_miou"],
    }
    if "pv_truth" in scores:
        iou_gt = scores["pv_truth"]["all"]["iou"]
        summary["layout_iou_pv_truth"] = _mean([iou_gt[i] for i in layout])
        summary["objects_iou_pv_truth"] = _mean([iou_gt[i] for i in objects])
    for name in LabelFreeBaselines.names:
        summary[f"{name}_miou"] = optimum["methods"][name]["miou"]
        summary[f"{name}_objects_miou"] = optimum["methods"][name]["objects_miou"]
    result["summary"] = summary
    return result


def _optimum(job: Job, a: DictConfig, refs: list, loader, bar) -> dict:
    """Free logits fitted to the training loss of ``refs`` (``optimum.fit_free_logits``),
    scored with the label-free baselines on the same samples."""
    space, dm = job.space, job.datamodule
    C, ml, grid = space.num_classes, space.multilabel, space.grid
    objects, layout = space.objects, space.layout
    assert job.supervision is not None and job.loss_terms is not None
    batches = list(loader(dm.make_split(a.split, dm.targets, train=False).select(refs)))
    progress = bar.add_task("audit: loss optimum", total=a.optimum_steps)
    logits = fit_free_logits(
        job.supervision, job.loss_terms, batches, (C, *grid.shape), a.optimum_steps,
        float(a.optimum_lr), lambda step, loss: bar.advance(progress),
    )  # fmt: skip
    eval_set = dm.make_split(a.split, TargetConfig(offsets=(0,), depth_source="pred"), train=False)
    baselines = job.baselines
    meters = {k: MaskedIoU(C, ml) for k in ("optimum", *baselines.names)}
    predicted = torch.zeros(C, dtype=torch.float64)
    true = torch.zeros(C, dtype=torch.float64)
    with torch.no_grad():
        for batch, p, ref in zip(batches, logits, loader(eval_set.select(refs))):
            bev_t, bev_v = batch["bev_target"], batch["bev_valid"]
            meters["optimum"].update(p, bev_t, bev_v)
            for k, pred in baselines(ref).items():
                meters[k].update(pred, bev_t, bev_v)
            pos = p > 0 if ml else id_onehot(p.argmax(1), C, 1)
            predicted += (pos & bev_v[:, None]).sum((0, 2, 3)).double()
            true += true_cells(bev_t, bev_v, ml, C).sum((0, 2, 3)).double()
    methods = {}
    for k, m in meters.items():
        iou = m.compute()["iou"].tolist()
        methods[k] = {
            "miou": sum(iou) / C,
            "objects_miou": sum(iou[i] for i in objects) / len(objects) if objects else None,
            "layout_miou": sum(iou[i] for i in layout) / len(layout) if layout else None,
            "iou": iou,
        }
    return {
        "samples": len(refs),
        "steps": a.optimum_steps,
        "lr": float(a.optimum_lr),
        "methods": methods,
        "predicted_cells": predicted.tolist(),
        "true_cells": true.tolist(),
    }
