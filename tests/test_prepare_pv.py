"""``python -m bevlab.data.prepare pv``: PV label PNGs with a class map imported into the
nuScenes and KITTI-360 fixtures, and read back by the adapters."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from bevlab.data.kitti360 import Kitti360Sequences
from bevlab.data.kitti360_index import Kitti360Index
from bevlab.data.nuscenes import NuScenesIndex, NuScenesSequences
from bevlab.data.prepare import main
from bevlab.geometry import BEVGrid
from bevlab.world.schemes import CITYSCAPES_TRAIN_IDS
from tests.fixtures.kitti360 import write_kitti360
from tests.fixtures.nuscenes import write_nuscenes
from tests.helpers import refused

CLASSES = {"classes": ["road", "car", "sky"], "to_bev": {"road": ["drivable_area"], "car": ["car"]}}


@pytest.fixture()
def nusc(tmp_path):
    root = write_nuscenes(tmp_path / "nuscenes")
    src = tmp_path / "labels"
    src.mkdir()
    frames = [f for fs in NuScenesIndex(root, "v1.0-mini").scenes.values() for f in fs]
    for f in frames:  # named after the image; car on the right half, sky on top
        ids = np.zeros((30, 40), np.uint8)
        ids[:, 20:], ids[:5] = 1, 2
        Image.fromarray(ids).save(src / f"{f.filename.split('/')[-1][:-4]}.png")
    (tmp_path / "map.json").write_text(json.dumps(CLASSES))
    args = ["pv", "--root", str(root), "--version", "v1.0-mini", "--from", str(src)]
    return root, src, frames, [*args, "--classes", str(tmp_path / "map.json"), "--name", "gsam"]


def test_nuscenes_import_lists_missing_frames_then_resumes(nusc, capsys):
    root, src, frames, args = nusc
    held = src / f"{frames[4].filename.split('/')[-1][:-4]}.png"
    held.rename(held.with_suffix(".bak"))
    assert main(args) == 1
    out = capsys.readouterr().out
    assert f'"imported": {len(frames) - 1}' in out and "no label in" in out and held.stem in out
    held.with_suffix(".bak").rename(held)
    assert main(args) == 0 and '"imported": 1,' in capsys.readouterr().out
    ds = NuScenesSequences(NuScenesIndex(root, "v1.0-mini"), "train", root / "bevlab" / "pon_labels",
                           size=(40, 30), pv_source="gsam")  # fmt: skip
    sem, ok = ds[0]["tgt_semantics"], ds[0]["tgt_valid"]
    assert sem[0, 4, 10, 30] and not sem[0, 4, 10, 5] and sem[0, 0, 10, 5]  # car right, road left
    assert ok[0, 10].all() and ok[0, 2].all() and not sem[0, :, 2].any()  # sky: a label of no class


def test_bad_class_map_or_ids_are_named_before_or_while_copying(nusc, tmp_path, capsys):
    root, src, frames, args = nusc
    (tmp_path / "map.json").write_text(
        json.dumps({"classes": ["road"], "to_bev": {"road": ["lane"]}})
    )
    refused(capsys, args, r"^python -m bevlab.data.prepare pv: error: .*map.json: 'road' maps "
            r"to 'lane', not a BEV class")  # fmt: skip
    assert not (root / "bevlab" / "pv" / "gsam").exists()
    (tmp_path / "map.json").write_text(json.dumps({"classes": ["road"], "to_bev": {}}))
    refused(capsys, args, r"\.png: ids \[1, 2\] beyond the 1 classes")


def test_kitti360_s4c_layout_imports_to_what_the_s4c_reader_reads(tmp_path):
    root = write_kitti360(tmp_path / "kitti360")
    s4c = root / "bevlab" / "pv" / "s4c"
    to_bev = {"road": "road", "car": "car"}
    (tmp_path / "cs.json").write_text(
        json.dumps(
            {"classes": list(CITYSCAPES_TRAIN_IDS), "to_bev": {k: [v] for k, v in to_bev.items()}}
        )
    )
    args = ["pv", "--dataset", "kitti360", "--root", str(root), "--from", str(s4c)]
    assert main([*args, "--classes", str(tmp_path / "cs.json"), "--name", "imported"]) == 0
    r = 25 / 42
    grid = BEVGrid(x=(0.0, 88 * r), y=(48 * r, -48 * r), resolution=r)
    kitti = Kitti360Index(root, root / "KITTI-360-BEV")
    direct = Kitti360Sequences(kitti, "val", grid, pv_to_bev=to_bev, size=(44, 16))[1]
    generic = Kitti360Sequences(
        kitti, "val", grid, pv_source="imported", pv_format="generic", size=(44, 16)
    )[1]
    assert torch.equal(direct["tgt_semantics"], generic["tgt_semantics"])
    assert torch.equal(direct["tgt_valid"], generic["tgt_valid"]) and direct["tgt_valid"].any()


def test_kitti360_folder_of_both_cameras_imports_the_left_cameras_labels(tmp_path):
    """S4C's folder holds image_00 and image_01; the right camera's labels (here all 255)
    must not replace the left camera's, which sort first."""
    root = write_kitti360(tmp_path / "kitti360")
    s4c = root / "bevlab" / "pv" / "s4c"
    for left in list(s4c.rglob("image_00/**/*.png")):
        right = Path(str(left).replace("image_00", "image_01"))
        right.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(np.full_like(np.asarray(Image.open(left)), 255)).save(right)
    (tmp_path / "cs.json").write_text(
        json.dumps({"classes": list(CITYSCAPES_TRAIN_IDS), "to_bev": {"road": ["road"]}})
    )
    args = ["pv", "--dataset", "kitti360", "--root", str(root), "--from", str(s4c)]
    assert main([*args, "--classes", str(tmp_path / "cs.json"), "--name", "both"]) == 0
    imported = sorted((root / "bevlab" / "pv" / "both").rglob("*.png"))
    assert imported
    for out in imported:
        seq, frame = out.parts[-2], out.name
        (left,) = s4c.glob(f"{seq}/image_00/*/{frame}")
        assert out.read_bytes() == left.read_bytes(), out
