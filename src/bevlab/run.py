"""Building and running jobs from composed Hydra configs (used by src/train.py and src/eval.py)."""

from __future__ import annotations

import copy
import json
import resource
import tempfile
import time
import warnings
from pathlib import Path

import lightning as L
import torch
from hydra.utils import instantiate
from lightning.pytorch.utilities import rank_zero_only
from lightning.pytorch.utilities.exceptions import SIGTERMException
from omegaconf import DictConfig, OmegaConf, open_dict
from rich.console import Console
from rich.table import Table

from bevlab.allocator import keep_freed_memory
from bevlab.config import overrides_hash
from bevlab.data.datamodule import (
    MODES,
    BEVDataModule,
    Kitti360DataModule,
    NuScenesDataModule,
    SyntheticDataModule,
    VSSimDataModule,
)
from bevlab.data.encodings import atomic_write_bytes
from bevlab.data.synthetic import TargetConfig, check_label_fraction
from bevlab.data.vssim import viewpoint_name
from bevlab.geometry import BEVGrid
from bevlab.lit.callbacks import StepTimer, Visualiser
from bevlab.lit.checkpointing import AtomicCheckpointIO, LastCheckpoint, SaveOnInterrupt
from bevlab.lit.curve import LearningCurve
from bevlab.lit.density_task import DensityFieldTask
from bevlab.lit.evaluation import SplitEvaluation, read_results
from bevlab.lit.task import BEVTask
from bevlab.losses import count_multiclass, count_multilabel
from bevlab.losses.motion import dynamic_class_mask
from bevlab.metrics import read_counts
from bevlab.models.baselines import LabelFreeBaselines
from bevlab.models.heads import FlowHead
from bevlab.results import BadMetrics, read_metrics
from bevlab.run_lock import hold_run_dir


def bev_grid(cfg: DictConfig) -> BEVGrid:
    g = cfg.dataset.grid
    return BEVGrid(x=g.x, y=g.y, resolution=g.resolution, z=g.z)


def build_datamodule(cfg: DictConfig, mode: str, rig: str | None = None) -> BEVDataModule:
    """The dataset's datamodule; with ``rig`` (synthetic only), the val split only, seen
    from that viewpoint."""
    common = dict(
        mode=mode,
        targets=OmegaConf.to_container(cfg.ablation.targets, resolve=True),
        label_fraction=cfg.ablation.label_fraction,
        batch_size=cfg.data.batch_size,
        num_workers=cfg.data.num_workers,
        seed=cfg.seed,
        max_val_samples=cfg.data.max_val_samples,
        curve_samples=cfg.data.get("curve_samples"),
        on_error=cfg.data.get("on_error", "stop"),
        target_images=mode == "density" or bool(cfg.data.get("target_images", False)),
    )
    if cfg.dataset.kind == "nuscenes":
        if rig is not None:
            raise ValueError("eval.viewpoints: only the synthetic world renders other viewpoints")
        d = cfg.dataset
        return NuScenesDataModule(
            root=d.root,
            version=d.version,
            labels_root=d.labels_root,
            size=tuple(d.image_size),
            depth_source=d.depth_source,
            pv_source=d.pv_source,
            target_frames=d.target_frames,
            grid=bev_grid(cfg),
            **common,
        )
    if cfg.dataset.kind == "kitti360":
        if rig is not None:
            raise ValueError("eval.viewpoints: only the synthetic world renders other viewpoints")
        d = cfg.dataset
        return Kitti360DataModule(
            root=d.root,
            labels_root=d.labels_root,
            grid=bev_grid(cfg),
            class_names=list(d.class_names),
            size=tuple(d.image_size),
            camera_height=d.camera_height,
            camera_pitch=d.camera_pitch,
            label_resolution=d.label_resolution,
            depth_source=d.depth_source,
            pv_root=d.pv_root,
            pv_source=d.pv_source,
            pv_format=d.pv_format,
            pv_to_bev=OmegaConf.to_container(d.pv_to_bev, resolve=True),
            fraction_rule=d.fraction_rule,
            **common,
        )
    if cfg.dataset.kind == "vssim":
        d = cfg.dataset
        if rig is None and d.world.get("rig_sampler"):
            raise ValueError(
                "dataset.world.rig_sampler: random rigs exist only in the synthetic world; "
                "recorded VS-Sim has its 8 viewpoints (use dataset=synthetic_vssim)"
            )
        rigs = [rig] if rig is not None else d.world.rig
        return VSSimDataModule(
            root=d.root,
            viewpoints=[viewpoint_name(r) for r in ([rigs] if isinstance(rigs, str) else rigs)],
            class_names=list(d.class_names),
            grid=bev_grid(cfg),
            tags=d.carla_tags,
            **common,
        )
    if cfg.dataset.kind != "synthetic":
        raise ValueError(
            f"dataset.kind: expected synthetic, nuscenes, kitti360 or vssim, got "
            f"'{cfg.dataset.kind}' (dataset '{cfg.dataset.name}')"
        )
    world = OmegaConf.to_container(cfg.dataset.world, resolve=True)
    if rig is not None:  # a fixed viewpoint: no random rigs of training
        world.update(rig=rig, splits={"val": world["splits"]["val"]}, rig_sampler=None)
    return SyntheticDataModule(
        world=world,
        cache_dir=cfg.paths.cache_dir,
        root=cfg.dataset.root,
        gen_workers=cfg.data.gen_workers,
        **common,
    )


def check_job(cfg: DictConfig) -> None:
    """Fail before any work (no dataset generated, no model built) on impossible values,
    naming the config key and what was expected."""
    if cfg.mode not in MODES:
        raise ValueError(f"mode: expected one of {MODES}, got '{cfg.mode}'")
    if cfg.model.get("baseline") is not None:
        group = str(cfg.model.baseline).lower()  # IPM: conf/model/ipm.yaml
        raise ValueError(
            f"model={group}: a non-learned baseline has nothing to train; "
            f"evaluate it with 'python src/eval.py model={group}'"
        )
    for key in ("trainer.max_steps", "trainer.ckpt_every", "data.batch_size"):
        value = OmegaConf.select(cfg, key)
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise ValueError(f"{key}: expected an integer >= 1, got {value!r}")
    grid = bev_grid(cfg)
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
    ):
        value = OmegaConf.select(cfg, key, default="stop")
        if value not in allowed:
            raise ValueError(f"{key}: expected one of {allowed}, got '{value}'")
    for name, t in cfg.loss.terms.items():
        term = instantiate(t.term, _partial_=True)(num_classes=len(names))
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
        instantiate(cfg.renderer, _partial_=True)(grid=grid, multilabel=cfg.dataset.multilabel)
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


def build_model(cfg: DictConfig) -> torch.nn.Module:
    """The BEV network of ``cfg.model`` on the dataset's grid and classes. With
    ``model.compile=true`` its forward is compiled in place (``nn.Module.compile``: the
    state dict keeps its keys, so checkpoints load into either)."""
    model_cfg = cfg.model.copy()
    with open_dict(model_cfg):
        compile_forward = bool(model_cfg.pop("compile", False))
    # objects are passed after instantiation: Hydra would turn a dataclass argument into a config
    model = instantiate(model_cfg, _partial_=True)(
        grid=bev_grid(cfg), num_classes=len(cfg.dataset.class_names)
    )
    if compile_forward:
        model.compile()
    return model


def build_task(cfg: DictConfig, mode: str, init_ckpt: str | None = None) -> BEVTask:
    grid = bev_grid(cfg)
    C, ml = len(cfg.dataset.class_names), cfg.dataset.multilabel
    model = build_model(cfg)
    renderer = (
        instantiate(cfg.renderer, _partial_=True)(grid=grid, multilabel=ml)
        if mode == "rendbev"
        else None
    )
    terms = {
        name: instantiate(t.term, _partial_=True)(num_classes=C)
        for name, t in cfg.loss.terms.items()
    }
    if cfg.loss.get("compile", False):
        # one kernel a term instead of a pass over the rendered pixels per operation; the
        # pixel count changes every batch: dynamic shapes, compiled once
        for term in terms.values():
            term.compile(dynamic=True)
    weights = {name: float(t.weight) for name, t in cfg.loss.terms.items()}
    return BEVTask(
        model,
        renderer,
        terms,
        weights,
        mode,
        C,
        ml,
        list(cfg.dataset.class_names),
        lr=cfg.optim.lr,
        weight_decay=cfg.optim.weight_decay,
        max_steps=cfg.trainer.max_steps,
        init_ckpt=init_ckpt,
        on_nonfinite=cfg.trainer.get("on_nonfinite", "stop"),
        **(motion_setup(cfg, model) if mode == "rendbev" else {}),
    )


def motion_setup(cfg: DictConfig, model=None) -> dict:
    """BEVTask's arguments of motion-aware RendBEV (``+motion=mask`` or ``+motion=flow``);
    none without a ``motion`` block. ``model`` None: check the config only."""
    motion = cfg.get("motion")
    if motion is None:
        return {}
    if motion.strategy == "mask":
        return {
            "dynamic_classes": dynamic_class_mask(
                list(cfg.dataset.class_names), list(motion.dynamic_classes)
            )
        }
    if motion.strategy != "flow":
        raise ValueError(f"motion.strategy: expected 'mask' or 'flow', got '{motion.strategy}'")
    if "DepthRenderer" not in str(cfg.renderer.get("_target_", "")):
        raise ValueError(
            f"motion.strategy=flow: the BEV flow is followed by the depth renderer only "
            f"(renderer=depth), got renderer._target_={cfg.renderer.get('_target_')}"
        )
    if model is None:
        return {}
    if not hasattr(model, "features"):
        raise ValueError("motion.strategy=flow: the model must expose features() (BEVNetwork)")
    return {
        "flow_head": FlowHead(model.decoder.out_channels, motion.hidden),
        "flow_smoothness": float(motion.smoothness),
    }


def estimate_class_weights(
    task: BEVTask, dm: BEVDataModule, run_dir: Path, max_samples: int = 64
) -> dict:
    """Count positives/negatives (multilabel) or class frequencies (multiclass) of the
    training targets once before fit, set them on the loss terms, save them."""
    ds = dm.train_set
    idx = torch.linspace(0, len(ds) - 1, min(max_samples, len(ds))).long().tolist()
    pos = neg = counts = None
    for i in idx:
        s = ds[i]
        if "skipped" in s:
            continue
        t, v = (
            (s["tgt_semantics"], s["tgt_valid"])
            if task.mode == "rendbev"
            else (s["bev_target"][None], s["bev_valid"][None])
        )
        if task.multilabel:
            p, n = count_multilabel(t, v)
            pos, neg = (p, n) if pos is None else (pos + p, neg + n)
        else:
            c = count_multiclass(t, v, task.num_classes)
            counts = c if counts is None else counts + c
    out = {}
    for name, term in task.loss_terms.items():
        if task.multilabel and hasattr(term, "set_counts"):
            term.set_counts(pos, neg)
            out[name] = {"pos_weight": term.pos_weight.tolist()}
        elif not task.multilabel and getattr(term, "estimate_weights", False):
            term.set_counts(counts)
            out[name] = {"class_weights": term.weight.tolist()}
    write_json(run_dir / "class_weights.json", out)
    return out


def evaluate(
    cfg: DictConfig, dm: BEVDataModule, task: BEVTask | None, split: str = "val"
) -> dict[str, dict]:
    """IoU of the model (if any) and of the two label-free baselines on a split, scored in
    Lightning's predict loop on the job's devices and precision (``bevlab.lit.evaluation``):
    per method ``iou``, ``miou``, ``miou_present`` (``MaskedIoU``) and ``sequences``, the
    counts per sequence (``SequenceCounts``)."""
    C, ml = len(cfg.dataset.class_names), cfg.dataset.multilabel
    baselines = LabelFreeBaselines(bev_grid(cfg), C, ml, cfg.eval.unproj_coarse)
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
    iou = res["iou"]
    obj = [class_names.index(c) for c in object_classes]
    out = {
        f"{prefix}/mIoU": float(res["miou"]),
        f"{prefix}/mIoU_present": float(res["miou_present"]),
        f"{prefix}/mIoU_objects": float(iou[obj].mean()) if obj else 0.0,
    }
    out.update({f"{prefix}/IoU/{c}": float(v) for c, v in zip(class_names, iou)})
    return out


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


def sequence_counts(res: dict[str, dict], names: list[str], model_prefix: str) -> dict:
    """``counts.json``'s content of ``evaluate``'s result: the model's counts under
    ``model_prefix``, each baseline's under ``baseline/<name>``."""
    return {
        (model_prefix if k == "model" else f"baseline/{k}"): r["sequences"].as_json(names)
        for k, r in res.items()
    }


@rank_zero_only
def print_table(
    results: dict[str, dict], class_names: list[str], object_classes: list[str], title: str
) -> None:
    table = Table(title=title)
    table.add_column("class")
    for k in results:
        table.add_column(k, justify="right")
    for i, c in enumerate(class_names):
        table.add_row(c, *[f"{float(r['iou'][i]):.3f}" for r in results.values()])
    obj = [class_names.index(c) for c in object_classes]
    table.add_row("[bold]mean", *[f"[bold]{float(r['miou']):.3f}" for r in results.values()])
    table.add_row("objects", *[f"{float(r['iou'][obj].mean()):.3f}" for r in results.values()])
    Console().print(table)


@rank_zero_only
def write_json(path: Path, data: dict) -> None:
    """A run's JSON output (rank 0 alone: the other ranks of a DDP launch hold the same)."""
    atomic_write_bytes(path, json.dumps(data, indent=1, sort_keys=True).encode())


def train(cfg: DictConfig, run_dir: Path, callbacks: list | None = None) -> dict:
    """One training job, or a recipe of ``stages`` (e.g. RendBEV pretraining, then fine-tuning).

    ``callbacks`` (e.g. a pruning callback) join the trainer of the job, or of the last stage.
    The run directory is held for the job (``bevlab.run_lock``): a second process with
    the same directory fails at once."""
    if not cfg.get("stages"):
        check_job(cfg)
        with hold_run_dir(run_dir):
            return train_stage(cfg, run_dir, callbacks)
    for overrides in cfg.stages.values():
        check_job(stage_config(cfg, overrides))
    with hold_run_dir(run_dir):
        return train_recipe(cfg, run_dir, callbacks)


def train_recipe(cfg: DictConfig, run_dir: Path, callbacks: list | None = None) -> dict:
    """The stages of a checked recipe, one after the other (see ``train``)."""
    build_datamodule(cfg, "rendbev")  # fails early on an unavailable dataset
    ckpt = cfg.get("pretrained_ckpt")
    field_ckpt = None  # a density stage's field, for the volumetric renderer of later stages
    metrics: dict = {}
    counts: dict = {}  # counts.json: each stage's under <stage>/, the last one's also bare
    last_counts: dict = {}
    done: dict = {}  # the metrics of the last stage that ran
    stage_dirs: dict[str, str] = {}  # written to stages.json: where each stage trained
    for name, overrides in cfg.stages.items():
        stage = stage_config(cfg, overrides)
        if field_ckpt is not None:
            OmegaConf.update(stage, "renderer.density.checkpoint", field_ckpt)
        if stage.mode == "density":
            if ckpt:
                continue  # the pretraining given by path needs no field
            stage_dir = field_dir(stage)
            field_ckpt, done = train_shared_stage(stage, stage_dir)
            metrics.update(stage_metrics(name, done))
        elif stage.mode == "rendbev":
            if ckpt:
                stage_dirs[name] = str(Path(ckpt).parent.parent)
                continue  # pretraining given by path
            stage_dir = pretrain_dir(stage)
            ckpt, done = train_shared_stage(stage, stage_dir)
            metrics.update(stage_metrics(name, done))
        else:
            if stage.mode == "finetune":
                OmegaConf.update(stage, "init_ckpt", ckpt, force_add=True)
            stage_dir = run_dir / name
            stage_dir.mkdir(parents=True, exist_ok=True)
            OmegaConf.save(stage, stage_dir / "config.yaml", resolve=True)
            done = train_stage(stage, stage_dir, callbacks)
            metrics.update(stage_metrics(name, done))
        stage_dirs[name] = str(stage_dir)
        last_counts = read_counts(stage_dir / "counts.json")
        counts.update({f"{name}/{k}": v for k, v in last_counts.items()})
    # the recipe's result is its last stage's, also unprefixed (DESIGN "Outputs")
    metrics.update(
        {
            k: v
            for k, v in done.items()
            if k.startswith(("val/", "curve/")) or k in ("step", "epoch")
        }
    )
    counts.update({k: v for k, v in last_counts.items() if k == "val"})
    write_json(run_dir / "stages.json", stage_dirs)
    write_json(run_dir / "counts.json", counts)
    write_json(run_dir / "metrics.json", metrics)
    return metrics


def train_shared_stage(stage: DictConfig, stage_dir: Path) -> tuple[str, dict]:
    """Train a stage that recipes share in its stable directory, unless it finished there
    (its ``metrics.json`` passes ``read_metrics`` at the stage's last step; a bad one is
    named and the stage resumes); returns its last checkpoint and its metrics."""
    with hold_run_dir(stage_dir, wait=True):
        try:
            return str(stage_dir / "checkpoints" / "last.ckpt"), read_metrics(
                stage_dir / "metrics.json", int(stage.trainer.max_steps)
            )
        except FileNotFoundError:
            pass
        except BadMetrics as e:
            print(f"{e}: training the stage again (it resumes from its last checkpoint)")
        stage_dir.mkdir(parents=True, exist_ok=True)
        OmegaConf.save(stage, stage_dir / "config.yaml", resolve=True)
        metrics = train_stage(stage, stage_dir)
    return str(stage_dir / "checkpoints" / "last.ckpt"), metrics


def stage_metrics(name: str, metrics: dict) -> dict:
    """A stage's scalar metrics under ``<stage>/`` (``pretrain/val/mIoU``, ``pretrain/epoch``)."""
    return {f"{name}/{k}": v for k, v in metrics.items() if not isinstance(v, dict)}


def stage_config(cfg: DictConfig, overrides) -> DictConfig:
    """A copy of ``cfg`` without ``stages``, with a stage's dotted-key overrides applied."""
    stage = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    stage.pop("stages")
    for key, value in overrides.items():
        OmegaConf.update(stage, key, value, force_add=True)
    return stage


def stable_dir(stage: DictConfig, kind: str, blocks: tuple[str, ...]) -> Path:
    """Stable directory ``<output_dir>/train/<kind>/<dataset>-<hash>`` of a stage that
    several recipes share, keyed by the config ``blocks`` that change it and by the seed,
    the target frames and the number of steps."""
    keys = {k: OmegaConf.to_container(stage[k], resolve=True) for k in blocks}
    keys["seed"] = stage.seed
    keys["targets"] = OmegaConf.to_container(stage.ablation.targets, resolve=True)
    keys["steps"] = stage.trainer.max_steps
    h = overrides_hash(json.dumps(keys, sort_keys=True))
    return Path(stage.paths.output_dir) / "train" / kind / f"{stage.dataset.name}-{h}"


def pretrain_dir(stage: DictConfig) -> Path:
    """A RendBEV pretraining, reused by every fine-tuning recipe on the same data and model."""
    return stable_dir(stage, "pretrain", ("dataset", "model", "renderer", "loss", "optim"))


def field_dir(stage: DictConfig) -> Path:
    """A density field's training, reused by every recipe on the same data."""
    return stable_dir(stage, "field", ("dataset", "field", "optim"))


def configure_process(trainer: DictConfig) -> None:
    """This process' CPU threads (``trainer.threads``) and allocator
    (``trainer.keep_freed_memory``: ``bevlab.allocator``); speed only, never results."""
    torch.set_num_threads(trainer.get("threads", torch.get_num_threads()))
    if trainer.get("keep_freed_memory", False):
        keep_freed_memory()


def learning_curve(cfg: DictConfig, run_dir: Path) -> LearningCurve | None:
    """The run's learning curve (``bevlab.lit.curve``): BEV jobs with
    ``trainer.curve_every`` > 0; None otherwise."""
    every = cfg.trainer.get("curve_every", 0)
    if cfg.mode == "density" or not every:
        return None
    return LearningCurve(
        run_dir / "curve.json", every, cfg.data.get("curve_samples"), cfg.trainer.max_steps
    )


def placement(cfg: DictConfig) -> dict:
    """Where and how a job's Trainers run: accelerator, devices, nodes, strategy, precision
    (``trainer.*``), the same for fitting and evaluation."""
    t = cfg.trainer
    return {
        "accelerator": t.accelerator,
        "devices": t.devices,
        "num_nodes": t.get("num_nodes", 1),
        "strategy": t.get("strategy", "auto"),
        "precision": t.precision,
    }


def make_trainer(
    cfg: DictConfig,
    run_dir: Path,
    timer: StepTimer,
    callbacks: list | None = None,
    curve: LearningCurve | None = None,
) -> L.Trainer:
    """The Lightning Trainer of a job: ``run_dir/checkpoints/last.ckpt`` every
    ``trainer.ckpt_every`` steps, when training ends and on SIGTERM / Ctrl-C, the step
    timer, the visualiser (BEV jobs), a progress bar, the configured logger; with a
    ``curve``, validation (of the datamodule's ``curve_set``) every ``curve.every`` steps."""
    last = run_dir / "checkpoints" / "last.ckpt"
    callbacks = [
        LastCheckpoint(last, cfg.trainer.ckpt_every),
        SaveOnInterrupt(last),
        timer,
        *(callbacks or []),
        *([curve] if curve else []),
    ]
    if cfg.mode != "density":  # the visualiser draws BEV predictions
        callbacks.append(Visualiser(str(run_dir), cfg.trainer.get("vis_every", 0)))
    if cfg.trainer.progress_bar:
        callbacks.append(L.pytorch.callbacks.RichProgressBar())
    logger = instantiate(cfg.logger, save_dir=str(run_dir)) if cfg.logger.get("_target_") else False
    return L.Trainer(
        **placement(cfg),
        max_steps=cfg.trainer.max_steps,
        val_check_interval=curve.every if curve else None,
        check_val_every_n_epoch=None,
        limit_val_batches=1.0 if curve else 0,
        num_sanity_val_steps=0,
        logger=logger,
        callbacks=callbacks,
        enable_progress_bar=cfg.trainer.progress_bar,
        log_every_n_steps=10,
        deterministic=cfg.trainer.deterministic,
        enable_model_summary=False,
        enable_checkpointing=False,  # LastCheckpoint writes the run's one checkpoint
        default_root_dir=str(run_dir),
        plugins=[AtomicCheckpointIO()],
    )


def eval_trainer(cfg: DictConfig) -> L.Trainer:
    """The Trainer that scores evaluation splits: the job's accelerator, devices, strategy
    and precision; no logger, checkpoint or callback but the progress bar."""
    return L.Trainer(
        **placement(cfg),
        logger=False,
        callbacks=[L.pytorch.callbacks.RichProgressBar()] if cfg.trainer.progress_bar else [],
        enable_progress_bar=cfg.trainer.progress_bar,
        enable_checkpointing=False,
        enable_model_summary=False,
        deterministic=cfg.trainer.deterministic,
    )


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


def fit(trainer: L.Trainer, task: L.LightningModule, dm: BEVDataModule, run_dir: Path) -> None:
    """``trainer.fit``, resuming from ``run_dir/checkpoints/last.ckpt`` if present (at any
    step: the datamodule's state puts the sampler where the run stopped)."""
    last = run_dir / "checkpoints" / "last.ckpt"
    try:
        with warnings.catch_warnings():
            # Lightning's warning counts only stateful DataLoaders; the datamodule resumes
            warnings.filterwarnings("ignore", "You're resuming from a checkpoint that ended")
            trainer.fit(task, datamodule=dm, ckpt_path=str(last) if last.is_file() else None)
    except SIGTERMException:
        raise SystemExit(143) from None  # checkpoint saved by SaveOnInterrupt


def check_trained(step: int, cfg: DictConfig, run_dir: Path) -> None:
    """A fit that ended before ``trainer.max_steps`` (and was not interrupted) is a
    RuntimeError: nothing untrained is evaluated or reported."""
    if step < cfg.trainer.max_steps:
        raise RuntimeError(
            f"{run_dir}: training stopped at step {step} of trainer.max_steps="
            f"{cfg.trainer.max_steps}; no metrics written"
        )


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


def train_stage(cfg: DictConfig, run_dir: Path, callbacks: list | None = None) -> dict:
    """Fit (resuming from ``checkpoints/last.ckpt`` if present), evaluate on val, write metrics.json."""
    if cfg.mode == "density":
        return train_density(cfg, run_dir, callbacks)
    t_start = time.time()
    L.seed_everything(cfg.seed, workers=True)
    configure_process(cfg.trainer)
    mode = cfg.mode
    dm = build_datamodule(cfg, mode)
    dm.prepare_data()
    dm.setup("fit")
    check_training_split(cfg, dm)
    init = cfg.get("init_ckpt")
    task = build_task(cfg, mode, init_ckpt=init)
    weights = estimate_class_weights(task, dm, run_dir)
    timer = StepTimer()
    curve = learning_curve(cfg, run_dir)
    trainer = make_trainer(cfg, run_dir, timer, callbacks, curve)
    fit(trainer, task, dm, run_dir)
    last = run_dir / "checkpoints" / "last.ckpt"
    step, epoch = int(trainer.global_step), int(trainer.current_epoch)
    if "spawn" in str(cfg.trainer.get("strategy", "")):
        # a spawned fit trains in child processes: take the result from its checkpoint
        task.load_model_weights(str(last))
        ck = AtomicCheckpointIO().load_checkpoint(last)
        step, epoch = int(ck["global_step"]), int(ck["epoch"])
    check_trained(step, cfg, run_dir)
    res = evaluate(cfg, dm, task, "val")
    names, objs = list(cfg.dataset.class_names), list(cfg.dataset.object_classes)
    counts = sequence_counts(res, names, "val")
    metrics = flat_metrics(res.pop("model"), names, objs, "val")
    for k, r in res.items():
        metrics.update(flat_metrics(r, names, objs, f"baseline/{k}"))
    viewpoints, viewpoint_counts = evaluate_viewpoints(cfg, task)
    metrics.update(viewpoints)
    counts.update(viewpoint_counts)
    write_json(run_dir / "counts.json", counts)  # before metrics.json: that marks the run done
    metrics.update(timer.summary(task))
    if curve is not None:
        final = {"step": step, "minutes": round(curve.train_seconds() / 60, 3)}
        curve.write(final | {"mIoU": metrics["val/mIoU"]})
        gain = curve.summary()["last_quarter_gain"]
        metrics.update({"curve/last_quarter_gain": gain} if gain is not None else {})
        metrics["curve/train_minutes"] = final["minutes"]
    metrics.update(
        {
            "step": step,
            "epoch": epoch,
            "wall_time_s": round(time.time() - t_start, 1),
            "nonfinite_skipped": task.nonfinite_skipped,
            **peak_memory(),
            "class_weights": weights,
        }
    )
    write_json(run_dir / "metrics.json", metrics)
    print_table(
        {
            "RendBEV" if mode == "rendbev" else mode: {
                "iou": torch.tensor([metrics[f"val/IoU/{c}"] for c in names]),
                "miou": torch.tensor(metrics["val/mIoU"]),
            },
            **res,
        },
        names,
        objs,
        f"val IoU ({cfg.dataset.name}, {mode}, step {step})",
    )
    return metrics


def build_density_task(cfg: DictConfig) -> DensityFieldTask:
    f = cfg.field
    return DensityFieldTask(
        instantiate(f.model),
        samples=f.samples,
        ssim_weight=f.ssim_weight,
        smoothness=f.smoothness,
        lr=cfg.optim.lr,
        weight_decay=cfg.optim.weight_decay,
        max_steps=cfg.trainer.max_steps,
        eval_range=tuple(f.eval_range),
        ray_stride=f.ray_stride,
    )


def train_density(cfg: DictConfig, run_dir: Path, callbacks: list | None = None) -> dict:
    """``mode=density``: self-supervised training of a density field (``field`` block) on
    the dataset's videos, then its rendered depth against the reference frames' depth of
    the val split (``val/depth/abs_rel``, ``rmse``, ``delta1``); writes metrics.json."""
    t_start = time.time()
    L.seed_everything(cfg.seed, workers=True)
    configure_process(cfg.trainer)
    dm = build_datamodule(cfg, "density")
    dm.prepare_data()
    dm.setup("fit")
    check_training_split(cfg, dm)
    task = build_density_task(cfg)
    timer = StepTimer()
    trainer = make_trainer(cfg, run_dir, timer, callbacks)
    fit(trainer, task, dm, run_dir)
    check_trained(int(trainer.global_step), cfg, run_dir)
    with tempfile.TemporaryDirectory(prefix="bevlab-eval-") as tmp:
        task.predict_out = Path(tmp) / "depth.json"
        run_predict(cfg, task, dm.split_dataloader("val"))
        depth = task.predict_results
        if depth is None:  # scored in spawned processes: rank 0 wrote them
            depth = json.loads(task.predict_out.read_text())
    task.predict_out = task.predict_results = None
    metrics = {
        **depth,
        **timer.summary(task),
        "step": int(trainer.global_step),
        "epoch": int(trainer.current_epoch),
        "wall_time_s": round(time.time() - t_start, 1),
        **peak_memory(),
    }
    write_json(run_dir / "metrics.json", metrics)
    table = Table(
        title=f"density field, val depth inside {list(cfg.field.eval_range)} m ({cfg.dataset.name}, step {metrics['step']})"
    )
    for k in ("abs_rel", "rmse", "delta1"):
        table.add_column(k, justify="right")
    table.add_row(
        *[
            f"{metrics.get(f'val/depth/{k}', float('nan')):.3f}"
            for k in ("abs_rel", "rmse", "delta1")
        ]
    )
    rank_zero_only(Console().print)(table)
    return metrics


def peak_memory() -> dict[str, float]:
    """High-water marks of this process: resident memory (MiB) and, on CUDA, the memory
    allocated by torch (MiB). The resident peak is Linux's VmHWM: ``getrusage``'s
    ``ru_maxrss`` also counts the parent's memory at the fork that started this process
    (a run started by a large process, e.g. a sweep or the benchmarks, read as large)."""
    try:
        with open("/proc/self/status") as f:
            hwm = next(int(line.split()[1]) for line in f if line.startswith("VmHWM:"))
    except (OSError, StopIteration):  # not Linux
        hwm = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    out = {"peak_rss_mib": round(hwm / 1024, 1)}  # both in KiB
    if torch.cuda.is_available():
        out["peak_gpu_mib"] = round(torch.cuda.max_memory_allocated() / 2**20, 1)
    return out


def evaluate_job(cfg: DictConfig, run_dir: Path) -> dict:
    """src/eval.py: a checkpoint (``ckpt_path``) or a baseline (``model=ipm``) on a split."""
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
        task = BEVTask(
            build_model(cfg),
            None,
            {},
            {},
            "supervised",
            len(cfg.dataset.class_names),
            cfg.dataset.multilabel,
            list(cfg.dataset.class_names),
        )
        task.load_model_weights(cfg.ckpt_path)
    dm = build_datamodule(cfg, "supervised")
    dm.prepare_data()
    dm.setup("validate")
    res = evaluate(cfg, dm, task, cfg.split)
    names, objs = list(cfg.dataset.class_names), list(cfg.dataset.object_classes)
    if task is None:
        res = {cfg.model.baseline: res[cfg.model.baseline]}
    metrics = {}
    for k, r in res.items():
        metrics.update(flat_metrics(r, names, objs, cfg.split if k == "model" else f"baseline/{k}"))
    write_json(run_dir / "counts.json", sequence_counts(res, names, cfg.split))
    write_json(run_dir / "metrics.json", metrics)
    print_table(res, names, objs, f"{cfg.split} IoU ({cfg.dataset.name})")
    return metrics
