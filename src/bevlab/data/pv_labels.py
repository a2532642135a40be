"""Perspective-view (pseudo)labels of a real dataset, mapped to the BEV classes.

A PV label map is a uint8 PNG of class ids (255 ignore) in some PV class scheme; a class
map says which BEV class(es) each PV class is. Two ways to state it:

- a folder's ``classes.json``: ``{"classes": [PV names, in id order], "to_bev": {PV name:
  [BEV classes]}}`` (bevlab's generic folder of PNGs);
- a known scheme and a mapping in the dataset config (S4C's Cityscapes train ids on
  KITTI-360: ``dataset.pv_to_bev``).

A PV class without a BEV class (sky, vegetation, poles...) is, in a multiclass set,
ignored (its 3D points are not at the height of the BEV class below them); in a
multilabel set, a valid label of none of the classes (negative for all), as PON's nuScenes
classes do not cover the ground everywhere.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import torch

IGNORE = 255


def read_class_map(path: Path) -> tuple[list[str], dict[str, list[str]]]:
    """(PV classes in id order, PV class -> BEV classes) of a class map file (a PV folder's
    ``classes.json``)."""
    path = Path(path)
    try:
        spec = json.loads(path.read_text())
        classes, to_bev = list(spec["classes"]), dict(spec["to_bev"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(
            f"{path}: expected {{'classes': [...], 'to_bev': {{name: [BEV classes]}}}} ({e})"
        ) from None
    return classes, to_bev


def _targets(
    classes: Sequence[str], to_bev: Mapping, bev_classes: Sequence[str], where: str
) -> list[list[int]]:
    """BEV class ids of each PV id; unknown names on either side are errors."""
    unknown = [name for name in to_bev if name not in classes]
    if unknown:
        raise ValueError(f"{where}: PV classes {unknown} are not among {list(classes)}")
    out = []
    for name in classes:
        bev = to_bev.get(name) or []
        bev = [bev] if isinstance(bev, str) else list(bev)
        for c in bev:
            if c not in bev_classes:
                raise ValueError(
                    f"{where}: '{name}' maps to '{c}', not a BEV class of {list(bev_classes)}"
                )
        out.append([bev_classes.index(c) for c in bev])
    if len(out) > IGNORE:
        raise ValueError(f"{where}: {len(out)} PV classes; ids 0..254 fit a uint8 map")
    return out


def multilabel_lut(
    classes: Sequence[str], to_bev: Mapping, bev_classes: Sequence[str], where: str
) -> tuple[torch.Tensor, torch.Tensor]:
    """(256, C) bool: the BEV classes of each PV id, and (256,) bool: ids that are labels
    (a PV class mapped to no BEV class is a valid label of none of them)."""
    lut = torch.zeros(256, len(bev_classes), dtype=torch.bool)
    for i, ids in enumerate(_targets(classes, to_bev, bev_classes, where)):
        lut[i, ids] = True
    valid = torch.zeros(256, dtype=torch.bool)
    valid[: len(classes)] = True
    return lut, valid


def multiclass_lut(
    classes: Sequence[str], to_bev: Mapping, bev_classes: Sequence[str], where: str
) -> torch.Tensor:
    """(256,) long: the BEV class id of each PV id, 255 (ignore) for PV classes without
    one and for ids beyond the scheme; a PV class may map to at most one BEV class."""
    lut = torch.full((256,), IGNORE, dtype=torch.long)
    for i, ids in enumerate(_targets(classes, to_bev, bev_classes, where)):
        if len(ids) > 1:
            raise ValueError(f"{where}: '{classes[i]}' maps to several classes of a multiclass set")
        if ids:
            lut[i] = ids[0]
    return lut
