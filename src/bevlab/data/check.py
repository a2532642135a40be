"""Scan a dataset on disk and report every problem at once:
``python -m bevlab.data.check [dataset=...] [mode=...] [profile=...] [root=<folder>]``.

The synthetic format: each sequence's ``meta.json`` (readable, complete, finite poses, K
and image size agree; with a config, the world it describes: every sequence of its splits
there, none else, of its seed, format version, scheme, image size and frame count) and
every frame file (present, readable, in its folder's format: bit
depth and channels; the size of the image; depth non-negative; PV ids within the scheme;
BEV labels within the classes).

A real dataset (nuScenes, KITTI-360, VS-Sim, in their native layouts): every file the job
of that config reads, split by split (the training split in the job's ``mode``, val and
test as evaluation reads them): images, BEV labels, depth and PV labels of every target
frame, each missing group with the command that makes it (the readers' own checks, all of
them at once). Exit code 1 when problems were found.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from bevlab.data.datamodule import BEVDataModule
from bevlab.formats.encodings import read_png
from bevlab.world.schemes import IGNORE, get_scheme
from bevlab.world.spec import DatasetSpec
from bevlab.world.writer import (
    FOLDERS,
    frame_problem,
    meta_problem,
    missing_sequences,
    spec_mismatch,
)


def check_sequence(seq_dir: Path, spec: DatasetSpec | None = None) -> list[str]:
    """Problems of one sequence folder, each as ``<file>: <what is wrong>``; with ``spec``,
    also how its metadata differs from that world's (``world.writer.spec_mismatch``)."""
    meta_path = seq_dir / "meta.json"
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError) as e:
        return [f"{meta_path}: unreadable metadata ({type(e).__name__}: {e})"]
    problem = meta_problem(meta)
    if problem:
        return [f"{meta_path}: incomplete metadata: {problem}"]
    split = seq_dir.parent.name
    if spec is not None and split in spec.splits:
        problem = spec_mismatch(meta, spec, split)
        if problem:
            return [f"{meta_path}: not the config's world: {problem}"]
    try:
        scheme = get_scheme(meta["scheme"])
    except (KeyError, ValueError) as e:
        return [f"{meta_path}: unknown label scheme ({e})"]
    W, H = meta["rig"]["width"], meta["rig"]["height"]
    frames = meta["frames"]
    problems = []
    K = np.asarray(meta.get("K"), dtype=float)
    if K.shape != (3, 3) or not np.isfinite(K).all():
        problems.append(f"{meta_path}: K is not a finite 3x3 matrix")
    for k, f in enumerate(frames):
        T = np.asarray(f.get("T_world_cam"), dtype=float)
        if T.shape != (4, 4) or not np.isfinite(T).all():
            problems.append(f"{meta_path}: frame {k}: T_world_cam is not a finite 4x4 matrix")
    C = len(meta["bev_classes"])
    n_pv = len(scheme.pv_classes)
    for k in range(len(frames)):
        for folder in FOLDERS:
            path = seq_dir / folder / f"{k:06d}.png"
            try:
                a = read_png(path)
            except OSError as e:  # missing files included (FileNotFoundError)
                problems.append(str(e))
                continue
            problem = frame_problem(folder, a, meta["multilabel"])
            if problem:
                problems.append(f"{path}: {problem}")
            elif folder != "bev" and a.shape[:2] != (H, W):
                problems.append(f"{path}: size {a.shape[1]}x{a.shape[0]}, K is for {W}x{H}")
            elif folder in ("semantics", "pseudo") and (a[a != IGNORE] >= n_pv).any():
                problems.append(f"{path}: PV ids beyond the {n_pv} classes of '{scheme.name}'")
            elif folder == "bev" and meta["multilabel"] and (a.astype(np.int64) >> (C + 1)).any():
                problems.append(f"{path}: label bits beyond the {C} classes and the invalid bit")
            elif folder == "bev" and not meta["multilabel"] and ((a >= C) & (a != IGNORE)).any():
                problems.append(f"{path}: label ids beyond 0..{C - 1} and {IGNORE}")
    return problems


def check_dataset(root: Path, spec: DatasetSpec | None = None) -> tuple[int, list[str]]:
    """(number of sequences scanned, problems) over every split folder under ``root``;
    with ``spec``, the sequences of its splits that are missing are problems too."""
    root = Path(root)
    seqs = sorted(p for p in root.glob("*/*") if p.is_dir())
    if not seqs:
        return 0, [f"{root}: no sequences (expected <split>/<seq_id>/ folders)"]
    problems: list[str] = []
    for s in seqs:
        problems += check_sequence(s, spec)
    for split in spec.splits if spec is not None else ():
        missing = missing_sequences(root, spec, split)
        if missing:
            problems.append(missing)
    return len(seqs), problems


def check_job_data(dm: BEVDataModule) -> tuple[int, list[str]]:
    """(samples, problems) of a real dataset for a job's datamodule (module docstring)."""
    try:
        dm.prepare_data()
    except (FileNotFoundError, ValueError) as e:
        return 0, str(e).splitlines()
    splits = [("train", lambda: dm.make_split("train", dm.targets, train=True))]
    splits += [(s, lambda s=s: dm.eval_set(s)) for s in ("val", "test") if dm.has_split(s)]
    n, problems = 0, []
    for split, make in splits:
        try:
            n += len(make())
        except (FileNotFoundError, ValueError) as e:
            problems += [f"{split}: {line}" for line in str(e).splitlines()]
    return n, problems


def main(argv: list[str]) -> int:
    root = next((a.split("=", 1)[1] for a in argv if a.startswith("root=")), None)
    if root is None:
        from omegaconf import OmegaConf

        from bevlab.config import compose_config
        from bevlab.data.datamodule import build_datamodule
        from bevlab.data.label_space import LabelSpace
        from bevlab.world.generate import cache_root

        cfg = compose_config("train", argv)
        if cfg.dataset.kind != "synthetic":
            dm = build_datamodule(
                cfg.dataset, cfg.data, cfg.ablation,
                mode=cfg.mode, grid=LabelSpace.of(cfg.dataset).grid, seed=cfg.seed,
            )  # fmt: skip
            n, problems = check_job_data(dm)
            for p in problems:
                print(p)
            print(
                f"check: {n} samples of {cfg.dataset.name} at {cfg.dataset.root} (mode "
                f"{cfg.mode}): {len(problems)} problem(s)"
            )
            return 1 if problems else 0
        spec = DatasetSpec.from_dict(OmegaConf.to_container(cfg.dataset.world, resolve=True))
        root = cfg.dataset.root or cache_root(cfg.paths.cache_dir, spec)
        n, problems = check_dataset(Path(root), spec)
    else:
        n, problems = check_dataset(Path(root))
    for p in problems:
        print(p)
    print(f"check: {n} sequences in {root}: {len(problems)} problem(s)")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
