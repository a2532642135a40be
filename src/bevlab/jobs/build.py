"""Components of a job, each built from its config block: the BEV network (``model``), the
renderer, the loss terms, the optimiser, the BEV task with its motion handling, and the
density-field task (``field``). The grid and the datamodule (``dataset.datamodule``) are
built by ``bevlab.data.datamodule``."""

from __future__ import annotations

import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, open_dict

from bevlab.data.datamodule import bev_grid
from bevlab.lit.density_task import DensityFieldTask
from bevlab.lit.task import BEVTask
from bevlab.losses.motion import dynamic_class_mask
from bevlab.models.heads import FlowHead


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


def build_renderer(cfg: DictConfig) -> torch.nn.Module:
    """The RendBEV renderer of ``cfg.renderer`` on the dataset's grid and label kind."""
    return instantiate(cfg.renderer, _partial_=True)(
        grid=bev_grid(cfg), multilabel=cfg.dataset.multilabel
    )


def build_loss_terms(cfg: DictConfig) -> dict[str, torch.nn.Module]:
    """The loss terms of ``cfg.loss.terms`` for the dataset's classes."""
    C = len(cfg.dataset.class_names)
    return {
        name: instantiate(t.term, _partial_=True)(num_classes=C)
        for name, t in cfg.loss.terms.items()
    }


def build_optimiser(cfg: DictConfig) -> dict:
    """``optim.optimizer`` and ``optim.scheduler`` as partials: the task calls them with
    its parameters and the optimiser, the scheduler also with ``trainer.max_steps``."""
    return {
        "optimizer": instantiate(cfg.optim.optimizer),
        "scheduler": instantiate(cfg.optim.scheduler),
    }


def build_task(cfg: DictConfig, mode: str, init_ckpt: str | None = None) -> BEVTask:
    """The BEV task of ``mode``: the network, the renderer (RendBEV), the loss terms
    (compiled with ``loss.compile``), the optimiser and the motion handling."""
    model = build_model(cfg)
    terms = build_loss_terms(cfg)
    if cfg.loss.get("compile", False):
        # one kernel a term instead of a pass over the rendered pixels per operation; the
        # pixel count changes every batch: dynamic shapes, compiled once
        for term in terms.values():
            term.compile(dynamic=True)
    return BEVTask(
        model,
        build_renderer(cfg) if mode == "rendbev" else None,
        terms,
        {name: float(t.weight) for name, t in cfg.loss.terms.items()},
        mode,
        len(cfg.dataset.class_names),
        cfg.dataset.multilabel,
        list(cfg.dataset.class_names),
        **build_optimiser(cfg),
        max_steps=cfg.trainer.max_steps,
        init_ckpt=init_ckpt,
        on_nonfinite=cfg.trainer.get("on_nonfinite", "stop"),
        **(motion_setup(cfg, model) if mode == "rendbev" else {}),
    )


def build_eval_task(cfg: DictConfig, ckpt_path: str) -> BEVTask:
    """A BEV task holding the network of ``cfg.model`` with the weights of ``ckpt_path``."""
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
    task.load_model_weights(ckpt_path)
    return task


def motion_setup(cfg: DictConfig, model=None) -> dict:
    """BEVTask's arguments of motion-aware RendBEV (``+motion=mask``, ``+motion=mask_moved``:
    only what moved more than ``motion.moved_m``, ``+motion=flow`` or ``+motion=flow_gated``:
    the flow gated by ``motion.dynamic_classes``); none without a ``motion`` block.
    ``model`` None: check the config only."""
    motion = cfg.get("motion")
    if motion is None:
        return {}
    if motion.strategy == "mask":
        return {
            "dynamic_classes": dynamic_class_mask(
                list(cfg.dataset.class_names), list(motion.dynamic_classes)
            ),
            "moved_m": moved_metres(cfg),
        }
    if motion.strategy != "flow":
        raise ValueError(f"motion.strategy: expected 'mask' or 'flow', got '{motion.strategy}'")
    if "DepthRenderer" not in str(cfg.renderer.get("_target_", "")):
        raise ValueError(
            f"motion.strategy=flow: the BEV flow is followed by the depth renderer only "
            f"(renderer=depth), got renderer._target_={cfg.renderer.get('_target_')}"
        )
    if cfg.renderer.get("segments") is not None:
        raise ValueError(
            "motion.strategy=flow: object-aware rendering (renderer.segments) does not "
            "follow a BEV flow; use renderer=depth, or +motion=mask with renderer=depth_objects"
        )
    gate = motion.get("dynamic_classes")
    gate = None if gate is None else dynamic_class_mask(list(cfg.dataset.class_names), list(gate))
    if model is None:
        return {}
    if not hasattr(model, "features"):
        raise ValueError("motion.strategy=flow: the model must expose features() (BEVNetwork)")
    return {
        "flow_head": FlowHead(model.decoder.out_channels, motion.hidden),
        "flow_smoothness": float(motion.smoothness),
        "flow_gate": gate,
    }


def moved_metres(cfg: DictConfig) -> float | None:
    """``motion.moved_m`` (masking only the objects that moved more than that), checked:
    it needs the per-pixel speed that the synthetic world writes with
    ``+dataset.world.speed=true``; None: every dynamic-class pixel of another frame."""
    moved = cfg.motion.get("moved_m")
    if moved is None:
        return None
    if isinstance(moved, bool) or not isinstance(moved, (int, float)) or moved < 0:
        raise ValueError(f"motion.moved_m: expected metres >= 0 or null, got {moved!r}")
    if cfg.dataset.kind != "synthetic" or not cfg.dataset.world.get("speed", False):
        raise ValueError(
            f"motion.moved_m: masking only the objects that moved needs the speed of what "
            f"each target pixel sees, which the synthetic world writes with "
            f"+dataset.world.speed=true (dataset '{cfg.dataset.name}' has none)"
        )
    return float(moved)


def build_density_task(cfg: DictConfig) -> DensityFieldTask:
    """The density field of ``cfg.field`` and its self-supervised training."""
    f = cfg.field
    return DensityFieldTask(
        instantiate(f.model),
        samples=f.samples,
        ssim_weight=f.ssim_weight,
        smoothness=f.smoothness,
        **build_optimiser(cfg),
        max_steps=cfg.trainer.max_steps,
        eval_range=tuple(f.eval_range),
        ray_stride=f.ray_stride,
    )
