"""Dataset over the synthetic world's on-disk format (see ``bevlab.world.writer``) and its
datamodule (``SyntheticDataModule``: the world generated on first use).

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

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from bevlab.data.datamodule import BEVDataModule
from bevlab.data.frames import ReferenceFrames, TargetConfig, target_frames
from bevlab.formats.encodings import (
    decode_depth,
    decode_multilabel,
    decode_occupancy,
    decode_speed,
    read_png,
)
from bevlab.world.generate import cache_root, generate
from bevlab.world.schemes import IGNORE, get_scheme
from bevlab.world.spec import DatasetSpec
from bevlab.world.writer import frame_problem, meta_problem, missing_sequences, spec_mismatch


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
    spec: DatasetSpec | None = None  # the world the config describes: the files must be it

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
            problem = self.spec and spec_mismatch(meta, self.spec, self.split)
            if problem:
                raise ValueError(
                    f"{m}: this world is not the one the config describes: {problem}. Point "
                    "dataset.root at the world of this config, or remove the folder to "
                    "generate it again"
                )
            self.meta[meta["seq_id"]] = meta
            self.index += [(meta["seq_id"], k) for k in range(len(meta["frames"]))]
        missing = self.spec and missing_sequences(self.root, self.spec, self.split)
        if missing:
            raise FileNotFoundError(
                f"{missing}; generate them with 'python -m bevlab.world.generate root={self.root}'"
            )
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


class SyntheticDataModule(BEVDataModule):
    """The synthetic world: generated on first use into the cache keyed by the spec hash
    (or read from ``root``); a ``viewpoint`` renders its val split from that rig."""

    viewpoints = True

    def __init__(
        self,
        world: dict,
        cache_dir: str,
        root: str | None = None,
        gen_workers: int = 2,
        viewpoint: str | None = None,
        **kwargs,
    ):
        super().__init__(viewpoint=viewpoint, **kwargs)
        world = dict(world)
        if viewpoint is not None:  # a fixed viewpoint: no random rigs of training
            world.update(rig=viewpoint, splits={"val": world["splits"]["val"]}, rig_sampler=None)
        self.spec = DatasetSpec.from_dict(world)
        self.root = Path(root) if root else cache_root(cache_dir, self.spec)
        self.gen_workers = gen_workers

    def prepare_data(self) -> None:
        generate(self.spec, self.root, workers=self.gen_workers)

    def has_split(self, split: str) -> bool:
        return split in self.spec.splits

    def make_split(self, split: str, targets: TargetConfig, train: bool) -> SyntheticSequences:
        label_free = train and self.label_free
        return SyntheticSequences(
            self.root,
            split,
            targets,
            load_bev=not label_free,
            with_targets=label_free or not train,
            seed=self.seed,
            on_error=self.on_error,
            load_occupancy=label_free and self.spec.occupancy,
            target_images=self.target_images,
            load_speed=self.spec.speed,
            spec=self.spec,
        )
