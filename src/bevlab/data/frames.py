"""Reference and target frames, shared by every dataset's reader: a sample is one reference
frame t of a sequence (``ReferenceFrames``) with its target frames t + offset
(``TargetConfig``: the offsets and the rendering supervision's ablation hooks), whose
depth, PV targets, poses and times ``target_frames`` assembles (keys: DESIGN.md, "Batch")."""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch.utils.data import Dataset

from bevlab.geometry import perturb_pose, relative_pose


@dataclass
class TargetConfig:
    """Ablation hooks of the rendering supervision (thesis Tables 3.8, 3.10-3.12)."""

    offsets: tuple[int, ...] = (-1, 0, 1, 2, 3, 4, 5, 6)
    depth_source: str = "pred"  # gt | pred (the emulated depth model)
    depth_noise: float = 0.0  # additive Gaussian sigma (m)
    pose_trans_sigma: float = 0.0  # per target frame (m)
    pose_rot_sigma: float = 0.0  # per axis (degrees)
    pv_source: str = "pseudo"  # gt | pseudo

    def __post_init__(self) -> None:
        self.offsets = tuple(int(o) for o in self.offsets)
        if not self.offsets:
            raise ValueError("ablation.offsets: expected a non-empty list of frame offsets, got []")
        if len(set(self.offsets)) != len(self.offsets):
            raise ValueError(f"ablation.offsets: duplicate offsets in {list(self.offsets)}")
        if self.depth_source not in ("gt", "pred"):
            raise ValueError(
                f"ablation.depth_source: expected 'gt' or 'pred', got '{self.depth_source}'"
            )
        if self.pv_source not in ("gt", "pseudo"):
            raise ValueError(
                f"ablation.pv_source: expected 'gt' or 'pseudo', got '{self.pv_source}'"
            )
        for k in ("depth_noise", "pose_trans_sigma", "pose_rot_sigma"):
            if getattr(self, k) < 0:
                raise ValueError(f"ablation.{k}: expected >= 0, got {getattr(self, k)}")


class ReferenceFrames(Dataset):
    """What every dataset of samples shares: ``index``, the reference frames (sequence,
    frame) pairs, one sample each, built by ``_load(i)``; with ``on_error='skip'``, a
    sample whose files are missing or bad becomes ``{"skipped": "<file>: <problem>"}``
    (``collate`` drops it and lists it)."""

    index: list[tuple[str, int]]
    on_error: str

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, i: int) -> dict:
        if self.on_error == "stop":
            return self._load(i)
        try:
            return self._load(i)
        except (OSError, ValueError) as e:
            return {"skipped": str(e)}

    def select(self, refs: list[tuple[str, int]]):
        """A view of this dataset restricted to the reference frames ``refs``."""
        sub = copy.copy(self)
        sub.index = list(refs)
        return sub


def target_frames(
    targets: TargetConfig,
    T_world: torch.Tensor,
    t: int,
    tgt: list[int],
    K: torch.Tensor,
    depth_of: Callable[[int], torch.Tensor],
    pv_of: Callable[[int], tuple[torch.Tensor, torch.Tensor]],
    g: torch.Generator,
    times: torch.Tensor,
    image_of: Callable[[int], torch.Tensor] | None = None,
) -> dict[str, torch.Tensor]:
    """The rendering-supervision keys of a sample with reference frame ``t`` and target
    frames ``tgt`` (indices into ``T_world`` (n, 4, 4), the true camera-to-world poses):
    depth (``depth_of(k)``: (H, W) metres, 0 = none) with the configured Gaussian noise,
    PV targets (``pv_of(k)``: BEV-class targets and their validity), relative poses
    T_ref_tgt with the configured per-target noise (the reference frame keeps its pose),
    ``tgt_is_ref`` (S,) bool: which target frames are the reference frame itself, and
    ``tgt_dt`` (S,) seconds from the reference frame to each target (``times`` (n,): each
    frame's time in seconds), and with ``image_of(k)`` ((3, H, W) in [0, 1]) the target
    images ``tgt_image`` (S, 3, H, W) (a learned density field reads them)."""
    depths, sems, valids = [], [], []
    for k in tgt:
        d = depth_of(k)
        if targets.depth_noise > 0:
            noisy = d + targets.depth_noise * torch.randn(d.shape, generator=g)
            d = torch.where(d > 0, noisy.clamp(min=0.1), d)
        sem, ok = pv_of(k)
        depths.append(d)
        sems.append(sem)
        valids.append(ok & (d > 0))
    T_ref_tgt = relative_pose(T_world[t], T_world[tgt])
    if targets.pose_trans_sigma > 0 or targets.pose_rot_sigma > 0:
        noisy = perturb_pose(T_ref_tgt, targets.pose_trans_sigma, targets.pose_rot_sigma, g)
        is_ref = torch.tensor([k == t for k in tgt])
        T_ref_tgt = torch.where(is_ref[:, None, None], T_ref_tgt, noisy)
    out = {
        "tgt_depth": torch.stack(depths),
        "tgt_K": K.expand(len(tgt), 3, 3).clone(),
        "T_ref_tgt": T_ref_tgt,
        "tgt_semantics": torch.stack(sems),
        "tgt_valid": torch.stack(valids),
        "tgt_is_ref": torch.tensor([k == t for k in tgt]),
        "tgt_dt": (times[tgt] - times[t]).float(),
    }
    if image_of is not None:
        out["tgt_image"] = torch.stack([image_of(k) for k in tgt])
    return out
