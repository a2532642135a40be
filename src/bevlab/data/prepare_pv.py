"""Import of precomputed PV (pseudo)label maps into a dataset's PV folder, checked frame by
frame: ``python -m bevlab.data.prepare pv``.

Input: a folder of single-channel uint8 PNGs (class ids, 255 ignore), found recursively
and matched to frames by name: nuScenes by the image's file name (``<image stem>.png``,
e.g. ``n015-...__CAM_FRONT__1532402927612460.png``), KITTI-360 by drive and frame (a
``2013_05_28_drive_*_sync`` folder above ``{frame:010d}.png``, as S4C's and most
segmenters' outputs are laid out; of a folder that holds both cameras, ``image_00/`` and
``image_01/``, only the left camera's ``image_00`` labels are read, the camera bevlab
trains on). Two inputs for one frame are an error naming both. A class map (``classes.json`` format of
``bevlab.data.pv_labels``) names the ids and their BEV classes; it is checked against the
dataset's BEV classes before anything is copied.

Output: ``<root>/bevlab/pv/<name>/`` in the generic layout the readers take (nuScenes
``<sample_data token>.png``, KITTI-360 ``<seq>/{frame:010d}.png`` with
``dataset.pv_format=generic``) and its ``classes.json``. Files already imported are
skipped (rerun to resume); frames without a label are listed, the others imported, and the
command exits 1 so that a partial import is not mistaken for a complete one.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bevlab.data.pv_labels import multiclass_lut, multilabel_lut, read_class_map
from bevlab.formats.encodings import read_png
from bevlab.formats.files import atomic_write_bytes

DRIVE = re.compile(r"\d{4}_\d{2}_\d{2}_drive_\d{4}_sync")
CAMERA = re.compile(r"image_\d{2}")
KITTI360_CAMERA = "image_00"  # the left perspective camera, the one bevlab reads


@dataclass
class PVFrame:
    match: str  # the name the input label is found by
    dest: str  # path under the PV folder, without .png


def index_inputs(folder: Path, dataset: str) -> dict[str, Path]:
    """The input PNGs by the name frames are matched with (KITTI-360: ``image_00`` only)."""
    out: dict[str, Path] = {}
    for p in sorted(Path(folder).rglob("*.png")):
        rel = p.relative_to(folder).parts[:-1]
        if dataset == "nuscenes":
            key = p.stem
        else:
            drive = next((part for part in reversed(rel) if DRIVE.fullmatch(part)), None)
            camera = next((part for part in rel if CAMERA.fullmatch(part)), KITTI360_CAMERA)
            if drive is None or not p.stem.isdigit() or camera != KITTI360_CAMERA:
                continue
            key = f"{drive}/{int(p.stem):010d}"
        if key in out:
            raise ValueError(f"{folder}: two labels for frame {key}: {out[key]} and {p}")
        out[key] = p
    return out


def check_class_map(path: Path, bev_classes: list[str], multilabel: bool) -> dict:
    """The class map at ``path`` (a classes.json file), checked against the BEV classes."""
    classes, to_bev = read_class_map(path)
    (multilabel_lut if multilabel else multiclass_lut)(classes, to_bev, bev_classes, str(path))
    return {"classes": classes, "to_bev": to_bev}


def import_pv(
    frames: list[PVFrame], source: Path, dest: Path, class_map: dict, dataset: str
) -> tuple[int, list[str]]:
    """Copy each frame's label into ``dest`` after checking it; (imported, missing)."""
    found = index_inputs(source, dataset)
    n_ids = len(class_map["classes"])
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "classes.json").write_text(json.dumps(class_map, indent=1))
    imported, missing = 0, []
    for f in frames:
        out = dest / f"{f.dest}.png"
        if out.is_file():
            continue
        src = found.get(f.match)
        if src is None:
            missing.append(f.match)
            continue
        ids = read_png(src)
        if ids.ndim != 2 or ids.dtype != np.uint8:
            raise ValueError(
                f"{src}: expected a single-channel uint8 id map, got {ids.dtype} {ids.shape}"
            )
        bad = np.unique(ids[(ids >= n_ids) & (ids != 255)])
        if bad.size:
            raise ValueError(
                f"{src}: ids {bad[:5].tolist()} beyond the {n_ids} classes of the class map"
            )
        atomic_write_bytes(out, src.read_bytes())  # an interrupted import leaves no half file
        imported += 1
    return imported, missing
