"""Components of a job, each built from its config block on the job's label space
(``bevlab.data.label_space``): the BEV network (``model``), the renderer and the rendering
supervision (``renderer``, ``motion``), the loss terms (``loss``), the optimiser
(``optim``), the BEV task and the density-field task (``field``). ``bevlab.jobs.job``
assembles them, with the datamodule, into a job."""

from __future__ import annotations

import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, open_dict

from bevlab.data.label_space import LabelSpace
from bevlab.lit.density_task import DensityFieldTask
from bevlab.lit.supervision import RenderingSupervision
from bevlab.lit.task import BEVTask
from bevlab.losses.motion import dynamic_class_mask
from bevlab.losses.weighted import LossTerms
from bevlab.models.heads import FlowHead


def build_model(model: DictConfig, space: LabelSpace) -> torch.nn.Module:
    """The BEV network of the ``model`` block on the space's grid and classes. With
    ``model.compile=true`` its forward is compiled in place (``nn.Module.compile``: the
    state dict keeps its keys, so checkpoints load into either)."""
    model_cfg = model.copy()
    with open_dict(model_cfg):
        compile_forward = bool(model_cfg.pop("compile", False))
    # objects are passed after instantiation: Hydra would turn a dataclass argument into a config
    network = instantiate(model_cfg, _partial_=True)(grid=space.grid, num_classes=space.num_classes)
    if compile_forward:
        network.compile()
    return network


def build_renderer(renderer: DictConfig, space: LabelSpace) -> torch.nn.Module:
    """The RendBEV renderer of the ``renderer`` block on the space's grid and label kind."""
    return instantiate(renderer, _partial_=True)(grid=space.grid, multilabel=space.multilabel)


def build_loss_terms(loss: DictConfig, space: LabelSpace) -> LossTerms:
    """The weighted loss terms of ``loss.terms`` for the space's classes, each compiled with
    ``loss.compile`` (one kernel a term instead of a pass over the rendered pixels per
    operation; the pixel count changes every batch: dynamic shapes, compiled once)."""
    terms = {
        name: instantiate(t.term, _partial_=True)(num_classes=space.num_classes)
        for name, t in loss.terms.items()
    }
    if loss.get("compile", False):
        for term in terms.values():
            term.compile(dynamic=True)
    return LossTerms(terms, {name: float(t.weight) for name, t in loss.terms.items()})


def build_optimiser(optim: DictConfig) -> dict:
    """``optim.optimizer`` and ``optim.scheduler`` as partials: the task calls them with
    its parameters and the optimiser, the scheduler also with ``trainer.max_steps``."""
    return {
        "optimizer": instantiate(optim.optimizer),
        "scheduler": instantiate(optim.scheduler),
    }


def build_supervision(cfg: DictConfig, space: LabelSpace) -> RenderingSupervision:
    """RendBEV's rendering supervision: the ``renderer`` block's renderer and the motion
    masking of ``+motion=mask`` / ``+motion=mask_moved`` (only what moved more than
    ``motion.moved_m``); a flow (``+motion=flow``) is the network's (``flow_parts``)."""
    motion = cfg.get("motion")
    masking: dict = {}
    if motion is not None and motion.strategy == "mask":
        masking = {
            "dynamic_classes": dynamic_class_mask(
                list(space.class_names), list(motion.dynamic_classes)
            ),
            "moved_m": moved_metres(motion, cfg.dataset),
        }
    elif motion is not None:
        check_flow(motion, cfg.renderer, space)
    return RenderingSupervision(
        build_renderer(cfg.renderer, space), multilabel=space.multilabel, **masking
    )


def check_flow(motion: DictConfig, renderer: DictConfig, space: LabelSpace) -> None:
    """``+motion=flow`` (or ``flow_gated``) with a renderer that can follow a BEV flow."""
    if motion.strategy != "flow":
        raise ValueError(f"motion.strategy: expected 'mask' or 'flow', got '{motion.strategy}'")
    if "DepthRenderer" not in str(renderer.get("_target_", "")):
        raise ValueError(
            f"motion.strategy=flow: the BEV flow is followed by the depth renderer only "
            f"(renderer=depth), got renderer._target_={renderer.get('_target_')}"
        )
    if renderer.get("segments") is not None:
        raise ValueError(
            "motion.strategy=flow: object-aware rendering (renderer.segments) does not "
            "follow a BEV flow; use renderer=depth, or +motion=mask with renderer=depth_objects"
        )
    if motion.get("dynamic_classes") is not None:
        dynamic_class_mask(list(space.class_names), list(motion.dynamic_classes))


def flow_parts(motion: DictConfig | None, space: LabelSpace, model: torch.nn.Module) -> dict:
    """BEVTask's arguments of ``+motion=flow`` / ``flow_gated`` (a flow head on the
    network's features, its smoothness weight, the gate of ``motion.dynamic_classes``);
    none for another motion strategy or none."""
    if motion is None or motion.strategy != "flow":
        return {}
    channels = getattr(getattr(model, "decoder", None), "out_channels", None)
    if not hasattr(model, "features") or not isinstance(channels, int):
        raise ValueError(
            "motion.strategy=flow: the model must expose features() and its decoder's "
            "out_channels (a BEVNetwork)"
        )
    gate = motion.get("dynamic_classes")
    return {
        "flow_head": FlowHead(channels, motion.hidden),
        "flow_smoothness": float(motion.smoothness),
        "flow_gate": None
        if gate is None
        else dynamic_class_mask(list(space.class_names), list(gate)),
    }


def moved_metres(motion: DictConfig, dataset: DictConfig) -> float | None:
    """``motion.moved_m`` (masking only the objects that moved more than that), checked:
    it needs the per-pixel speed that the synthetic world writes with
    ``+dataset.world.speed=true``; None: every dynamic-class pixel of another frame."""
    moved = motion.get("moved_m")
    if moved is None:
        return None
    if isinstance(moved, bool) or not isinstance(moved, (int, float)) or moved < 0:
        raise ValueError(f"motion.moved_m: expected metres >= 0 or null, got {moved!r}")
    if dataset.kind != "synthetic" or not dataset.world.get("speed", False):
        raise ValueError(
            f"motion.moved_m: masking only the objects that moved needs the speed of what "
            f"each target pixel sees, which the synthetic world writes with "
            f"+dataset.world.speed=true (dataset '{dataset.name}' has none)"
        )
    return float(moved)


def build_task(
    cfg: DictConfig,
    space: LabelSpace,
    mode: str,
    model: torch.nn.Module,
    supervision: RenderingSupervision | None,
    loss_terms: LossTerms,
) -> BEVTask:
    """The BEV task of ``mode`` training ``model`` on the given supervision (RendBEV) and
    loss terms: the optimiser (``optim``), the flow head (``+motion=flow``),
    ``trainer.max_steps`` and ``trainer.on_nonfinite``."""
    return BEVTask(
        model=model,
        space=space,
        mode=mode,
        supervision=supervision,
        loss_terms=loss_terms,
        **build_optimiser(cfg.optim),
        max_steps=cfg.trainer.max_steps,
        on_nonfinite=cfg.trainer.get("on_nonfinite", "stop"),
        **(flow_parts(cfg.get("motion"), space, model) if mode == "rendbev" else {}),
    )


def build_density_task(f: DictConfig, optim: DictConfig, max_steps: int) -> DensityFieldTask:
    """The density field of the ``field`` block and its self-supervised training."""
    return DensityFieldTask(
        instantiate(f.model),
        samples=f.samples,
        ssim_weight=f.ssim_weight,
        smoothness=f.smoothness,
        **build_optimiser(optim),
        max_steps=max_steps,
        eval_range=tuple(f.eval_range),
        ray_stride=f.ray_stride,
    )
