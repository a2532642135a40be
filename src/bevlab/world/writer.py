"""The synthetic world's on-disk format (documented in DESIGN.md, "Synthetic world format").

Per sequence ``<root>/<split>/<seq_id>/``: ``rgb/``, ``depth/``, ``semantics/``,
``pseudo/``, ``depth_pred/``, ``bev/`` (and ``occupancy/`` with ``spec.occupancy``,
``speed/`` with ``spec.speed``) PNGs
named ``{frame:06d}.png`` and ``meta.json``
(rig, K, nominal T_bev_cam, true T_world_cam per frame, label scheme, class names,
depth scale). ``meta.json`` is written last and atomically: a sequence without it is
incomplete and is regenerated.
"""

from __future__ import annotations

import json
from pathlib import Path

from bevlab.formats.encodings import (
    DEPTH_SCALE,
    SPEED_SCALE,
    encode_depth,
    encode_multilabel,
    encode_occupancy,
    encode_speed,
    write_png,
)
from bevlab.formats.files import atomic_write_bytes
from bevlab.world.sequence import RenderedSequence
from bevlab.world.spec import FORMAT_VERSION, DatasetSpec

FOLDERS = ("rgb", "depth", "semantics", "pseudo", "depth_pred", "bev")
# what a reader needs from meta.json (written below)
META_KEYS = (
    "seq_id",
    "scheme",
    "multilabel",
    "bev_classes",
    "depth_scale",
    "rig",
    "K",
    "T_bev_cam",
    "frames",
)


def meta_problem(meta) -> str | None:
    """What is missing from a sequence's parsed ``meta.json`` (None when complete)."""
    if not isinstance(meta, dict):
        return f"expected a JSON object, got {type(meta).__name__}"
    missing = [k for k in META_KEYS if k not in meta]
    if missing:
        return f"keys {missing} missing (expected {list(META_KEYS)})"
    rig = meta["rig"]
    if not isinstance(rig, dict) or "width" not in rig or "height" not in rig:
        return "rig has no width and height"
    if not isinstance(meta["frames"], list) or not meta["frames"]:
        return "frames: expected a non-empty list"
    return None


def spec_mismatch(meta: dict, spec: DatasetSpec, split: str) -> str | None:
    """How a complete sequence's ``meta.json`` differs from what ``spec`` generates for
    ``split`` (None when it is that spec's sequence): its id among the split's, the
    format version, the seed (its town's seed), the label scheme, the image size and the
    frame count."""
    towns = {seq_id: t for t, _, seq_id in spec.sequence_ids(split)}
    seq_id = meta["seq_id"]
    if seq_id not in towns:
        s = spec.splits[split]
        return (
            f"sequence {seq_id} is not one of dataset.world.splits.{split}'s "
            f"({s.towns} towns x {s.sequences_per_town} sequences)"
        )
    found = {
        "format version": (meta.get("format_version"), FORMAT_VERSION),
        "town seed (dataset.world.seed)": (
            meta.get("town_seed"),
            spec.town_seed(split, towns[seq_id]),
        ),
        "label scheme (dataset.world.scheme)": (meta["scheme"], spec.scheme),
        "image size (dataset.world.width x height)": (
            f"{meta['rig']['width']}x{meta['rig']['height']}",
            f"{spec.width}x{spec.height}",
        ),
        "frames (dataset.world.frames)": (len(meta["frames"]), spec.frames),
    }
    wrong = [f"{k} {got!r}, expected {want!r}" for k, (got, want) in found.items() if got != want]
    return "; ".join(wrong) if wrong else None


def missing_sequences(root: Path, spec: DatasetSpec, split: str) -> str | None:
    """The sequences of ``spec``'s ``split`` that have no ``<root>/<split>/<seq_id>/meta.json``,
    as one line naming the folder, their count and the first (None when none is missing)."""
    split_dir = Path(root) / split
    missing = [
        i for _, _, i in spec.sequence_ids(split) if not (split_dir / i / "meta.json").is_file()
    ]
    if not missing:
        return None
    return (
        f"{split_dir}: {len(missing)} sequences of dataset.world.splits.{split} missing "
        f"(e.g. {missing[0]})"
    )


def frame_problem(folder: str, array, multilabel: bool) -> str | None:
    """What is wrong with the decoded PNG ``array`` of a frame file in ``folder`` (None
    when it has the format written below): RGB is 8-bit with 3 channels; depth, and the
    bit-packed multilabel BEV labels and occupancy, are 16-bit single-channel; PV and
    multiclass BEV ids are 8-bit single-channel."""
    if folder == "rgb":
        want, dtype = "an 8-bit RGB image (H, W, 3)", "uint8"
        ok = array.ndim == 3 and array.shape[2] == 3
    else:
        sixteen = folder in ("depth", "depth_pred", "occupancy") or (folder == "bev" and multilabel)
        dtype = "uint16" if sixteen else "uint8"
        want = f"a {'16' if sixteen else '8'}-bit single-channel PNG"
        ok = array.ndim == 2
    if ok and str(array.dtype) == dtype:
        return None
    return f"expected {want}, got {array.dtype} of shape {tuple(array.shape)}"


def sequence_dir(root: Path, seq_id: str) -> Path:
    return Path(root) / seq_id.split("_")[0] / seq_id


def is_complete(root: Path, seq_id: str) -> bool:
    return (sequence_dir(root, seq_id) / "meta.json").is_file()


def write_sequence(root: Path, spec: DatasetSpec, seq: RenderedSequence) -> Path:
    """Write every frame's files, then ``meta.json``. Returns the sequence folder."""
    d = sequence_dir(root, seq.seq_id)
    scheme = spec.label_scheme()
    for k, f in enumerate(seq.frames):
        name = f"{k:06d}.png"
        write_png(d / "rgb" / name, f.rgb.numpy())
        write_png(d / "depth" / name, encode_depth(f.depth))
        write_png(d / "semantics" / name, f.semantics.numpy())
        write_png(d / "pseudo" / name, f.pseudo.numpy())
        write_png(d / "depth_pred" / name, encode_depth(f.depth_pred))
        bev = encode_multilabel(f.bev, f.bev_valid) if scheme.multilabel else f.bev.numpy()
        write_png(d / "bev" / name, bev)
        if f.occupancy is not None:
            write_png(d / "occupancy" / name, encode_occupancy(f.occupancy))
        if f.speed is not None:
            write_png(d / "speed" / name, encode_speed(f.speed))
    rig = seq.rig
    meta = {
        "format_version": FORMAT_VERSION,
        "seq_id": seq.seq_id,
        "town_seed": seq.town_seed,
        "scheme": scheme.name,
        "multilabel": scheme.multilabel,
        "bev_classes": list(scheme.bev_classes),
        "pv_classes": list(scheme.pv_classes),
        "ignore_index": 255,
        "depth_scale": DEPTH_SCALE,
        "speed_scale": SPEED_SCALE if seq.frames[0].speed is not None else None,
        "rig": {
            "name": rig.name,
            "width": rig.width,
            "height": rig.height,
            "hfov": rig.hfov,
            "mount": vars(rig.mount),
        },
        "K": rig.K().tolist(),
        "T_bev_cam": rig.T_bev_cam().tolist(),
        "grid": {
            "x": list(spec.grid_x),
            "y": list(spec.grid_y),
            "resolution": spec.resolution,
            "z": list(spec.grid_z),
        },
        "fps": spec.fps,
        "occupancy_z_bins": int(seq.frames[0].occupancy.shape[0])
        if seq.frames[0].occupancy is not None
        else 0,
        "frames": [
            {"index": k, "time": round(f.time, 6), "T_world_cam": f.T_world_cam.tolist()}
            for k, f in enumerate(seq.frames)
        ],
    }
    atomic_write_bytes(d / "meta.json", json.dumps(meta, indent=1, sort_keys=True).encode())
    return d
