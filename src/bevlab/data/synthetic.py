"""Dataset over the synthetic world's on-disk format (see ``bevlab.world.writer``).

One sample = one reference frame t of a sequence and its target frames t + offset
(offsets clipped at the sequence ends). Keys follow DESIGN.md ("Batch"):
    image (3, H, W) float in [0, 1], K (3, 3), T_bev_cam (4, 4) nominal,
    tgt_depth (S, H, W) metres (0 = none), tgt_K (S, 3, 3), T_ref_tgt (S, 4, 4),
    tgt_semantics (S, C, H, W) bool (multilabel) or (S, H, W) long BEV ids (255 ignore),
    tgt_valid (S, H, W) bool, tgt_is_ref (S,) bool (the target is frame t), tgt_dt (S,)
    seconds from t, tgt_image (S, 3, H, W) when ``target_images``, tgt_speed (S, H, W)
    m/s (the speed of the object each target pixel sees, 0 for what stands still) when
    ``load_speed``, occupancy (Z, Hb, Wb) bool when ``load_occupancy``, and,
    only when ``load_bev``, bev_target
    ((C, Hb, Wb) bool or (Hb, Wb) long) and bev_valid (Hb, Wb); meta: sample ids.
PV targets are mapped to BEV classes by the label scheme's ``pv_to_bev``.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from bevlab.formats.encodings import (
    decode_depth,
    decode_multilabel,
    decode_occupancy,
    decode_speed,
    read_png,
)
from bevlab.geometry import perturb_pose, relative_pose
from bevlab.world.schemes import IGNORE, get_scheme
from bevlab.world.writer import frame_problem, meta_problem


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


@dataclass
class SyntheticSequences(ReferenceFrames):
    """Samples of one split. ``frames``: optional list of (seq_id, frame) references to use."""

    root: Path
    split: str
    targets: TargetConfig = field(default_factory=TargetConfig)
    load_bev: bool = True
    with_targets: bool = True
    seed: int = 0
    on_error: str = "stop"  # stop | skip: a bad sample becomes {"skipped": message}
    load_occupancy: bool = False  # the reference frame's world occupancy (Z, Hb, Wb)
    target_images: bool = False  # tgt_image (S, 3, H, W) with the targets
    load_speed: bool = False  # tgt_speed (S, H, W) with the targets

    def __post_init__(self) -> None:
        if self.on_error not in ("stop", "skip"):
            raise ValueError(f"data.on_error: expected stop or skip, got '{self.on_error}'")
        self.root = Path(self.root)
        split_dir = self.root / self.split
        metas = sorted(split_dir.glob("*/meta.json"))
        if not metas:
            raise FileNotFoundError(
                f"{split_dir}: no sequences (expected <seq_id>/meta.json folders); generate them with "
                f"'python -m bevlab.world.generate root={self.root}'"
            )
        self.meta = {}
        self.index: list[tuple[str, int]] = []
        for m in metas:
            try:
                meta = json.loads(m.read_text())
            except (OSError, ValueError) as e:
                raise ValueError(f"{m}: unreadable sequence metadata ({e})") from None
            problem = meta_problem(meta)
            if problem:
                raise ValueError(f"{m}: incomplete sequence metadata: {problem}")
            self.meta[meta["seq_id"]] = meta
            self.index += [(meta["seq_id"], k) for k in range(len(meta["frames"]))]
        first = next(iter(self.meta.values()))
        self.scheme = get_scheme(first["scheme"])
        self.multilabel = first["multilabel"]
        self.num_classes = len(first["bev_classes"])
        self._pv_lut = (
            self.scheme.pv_to_bev_lut().bool() if self.multilabel else self.scheme.pv_to_bev_ids()
        )
        self._pv_ok = self.scheme.pv_valid_ids()

    def _path(self, seq_id: str, folder: str, k: int) -> Path:
        return self.root / self.split / seq_id / folder / f"{k:06d}.png"

    def _read(self, seq_id: str, folder: str, k: int) -> np.ndarray:
        """Frame k's file of ``folder``, checked against the format it was written in
        (``world.writer.frame_problem``: a grey RGB or an 8-bit depth PNG is named)."""
        path = self._path(seq_id, folder, k)
        array = read_png(path)
        problem = frame_problem(folder, array, self.multilabel)
        if problem:
            raise ValueError(f"{path}: {problem}")
        return array

    def _rgb(self, seq_id: str, k: int) -> torch.Tensor:
        """Frame k's image (3, H, W) in [0, 1]."""
        return torch.from_numpy(self._read(seq_id, "rgb", k)).permute(2, 0, 1).float() / 255.0

    def _pv_targets(self, ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        ids = ids.long()
        valid = self._pv_ok[ids]
        if self.multilabel:
            return self._pv_lut[ids.clamp(max=self._pv_lut.shape[0] - 1)].permute(2, 0, 1), valid
        return self._pv_lut[ids], valid

    def _load(self, i: int) -> dict:
        seq_id, t = self.index[i]
        meta = self.meta[seq_id]
        K = torch.tensor(meta["K"])
        T_world = torch.tensor([f["T_world_cam"] for f in meta["frames"]])
        rgb = self._rgb(seq_id, t)
        H, W = rgb.shape[1:]
        if meta["rig"]["width"] != W or meta["rig"]["height"] != H:
            raise ValueError(
                f"{self._path(seq_id, 'rgb', t)}: image is {W}x{H} but its K is for "
                f"{meta['rig']['width']}x{meta['rig']['height']}"
            )
        n = len(meta["frames"])
        tgt = [min(max(t + o, 0), n - 1) for o in self.targets.offsets]
        if K.shape != (3, 3) or not torch.isfinite(K).all():
            raise ValueError(
                f"{self.root / self.split / seq_id / 'meta.json'}: K is not a finite 3x3 "
                f"matrix: {meta['K']}"
            )
        for k in {t, *tgt} if self.with_targets else {t}:
            if not torch.isfinite(T_world[k]).all():
                raise ValueError(
                    f"{self.root / self.split / seq_id / 'meta.json'}: frame {k}: pose "
                    f"T_world_cam contains NaN/inf"
                )
        out = {
            "image": rgb,
            "K": K,
            "T_bev_cam": torch.tensor(meta["T_bev_cam"]),
            "meta": {"seq_id": seq_id, "frame": t},
        }
        if self.with_targets:
            depth_dir = "depth" if self.targets.depth_source == "gt" else "depth_pred"
            pv_dir = "semantics" if self.targets.pv_source == "gt" else "pseudo"
            out.update(
                target_frames(
                    self.targets,
                    T_world,
                    t,
                    tgt,
                    K,
                    lambda k: decode_depth(self._read(seq_id, depth_dir, k), meta["depth_scale"]),
                    lambda k: self._pv_targets(torch.from_numpy(self._read(seq_id, pv_dir, k))),
                    torch.Generator().manual_seed(self.seed * 1_000_003 + i),
                    torch.tensor([f["time"] for f in meta["frames"]], dtype=torch.float64),
                    (lambda k: self._rgb(seq_id, k)) if self.target_images else None,
                )
            )
        if self.with_targets and self.load_speed:
            scale = meta.get("speed_scale")
            if not scale:
                raise ValueError(
                    f"{self.root / self.split / seq_id / 'meta.json'}: the dataset has no "
                    f"per-pixel speed; generate it with +dataset.world.speed=true"
                )
            out["tgt_speed"] = torch.stack(
                [decode_speed(self._read(seq_id, "speed", k), scale) for k in tgt]
            )
        if self.load_occupancy:
            z = meta.get("occupancy_z_bins", 0)
            if not z:
                raise ValueError(
                    f"{self.root / self.split / seq_id / 'meta.json'}: the dataset has no world "
                    f"occupancy; generate it with dataset.world.occupancy=true"
                )
            out["occupancy"] = decode_occupancy(self._read(seq_id, "occupancy", t), z)
        if self.load_bev:
            path = self._path(seq_id, "bev", t)
            raw = self._read(seq_id, "bev", t)
            if self.multilabel:
                labels, valid = decode_multilabel(raw, self.num_classes, path)
                out.update(bev_target=labels, bev_valid=valid)
            else:
                ids = torch.from_numpy(raw).long()
                bad = (ids >= self.num_classes) & (ids != IGNORE)
                if bad.any():
                    raise ValueError(
                        f"{path}: label ids {ids[bad].unique().tolist()} outside 0..{self.num_classes - 1} and 255"
                    )
                out.update(bev_target=ids, bev_valid=ids != IGNORE)
        return out


def check_label_fraction(fraction: float) -> None:
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"ablation.label_fraction: expected a value in (0, 1], got {fraction}")


def label_fraction(
    refs: list[tuple[str, int]],
    fraction: float,
    rule: str = "first",
    seed: int = 0,
    frames_per_sequence: int | None = None,
) -> list[tuple[str, int]]:
    """The labelled subset of reference frames.

    ``first`` (Semi-BEVseg's rule): the first ceil(fraction * n) frames of each sequence
    (at least one); with ``frames_per_sequence``, the first int(fraction * that) frames,
    as Semi-BEVseg counts for nuScenes (40 keyframes a scene: 5 % -> 2). ``random``: a
    seeded random subset of the same size overall.
    """
    check_label_fraction(fraction)
    by_seq: dict[str, list[int]] = {}
    for s, k in refs:
        by_seq.setdefault(s, []).append(k)
    if rule == "first":
        out = []
        for s, ks in by_seq.items():
            ks = sorted(ks)
            n = (
                int(fraction * frames_per_sequence)
                if frames_per_sequence
                else math.ceil(fraction * len(ks))
            )
            out += [(s, k) for k in ks[: max(1, n)]]
        return out
    if rule == "random":
        n = max(1, round(fraction * len(refs)))
        g = torch.Generator().manual_seed(seed)
        return [refs[i] for i in sorted(torch.randperm(len(refs), generator=g)[:n].tolist())]
    raise ValueError(f"label fraction rule must be 'first' or 'random', got '{rule}'")
