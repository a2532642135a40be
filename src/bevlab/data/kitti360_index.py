"""KITTI-360's native files (layout: ``bevlab.data.kitti360``, docs/formats.md): paths,
the rectified cam0's calibration and poses, SkyEye's KITTI-360-BEV metadata, splits and
label-fraction files (``Kitti360Index``)."""

from __future__ import annotations

from pathlib import Path

import msgpack
import torch


def frame_id(seq: str, frame: int) -> str:
    """SkyEye's sample id, e.g. ``2013_05_28_drive_0000_sync;0000000123``."""
    return f"{seq};{frame:010d}"


def image_path(root: Path, seq: str, frame: int) -> Path:
    """The rectified cam0 image of a frame."""
    return Path(root) / "data_2d_raw" / seq / "image_00" / "data_rect" / f"{frame:010d}.png"


def read_perspective(path: Path) -> tuple[torch.Tensor, tuple[int, int]]:
    """K (3, 3) of the rectified cam0 (``P_rect_00``) and its image size (W, H) (``S_rect_00``)."""
    try:
        lines = dict(line.split(":", 1) for line in path.read_text().splitlines() if ":" in line)
        P = torch.tensor([float(v) for v in lines["P_rect_00"].split()]).view(3, 4)
        W, H = (round(float(v)) for v in lines["S_rect_00"].split())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: file is missing") from None
    except (KeyError, ValueError, RuntimeError) as e:
        raise ValueError(
            f"{path}: expected lines 'P_rect_00: <12 floats>' and 'S_rect_00: <W> <H>' ({e})"
        ) from None
    return P[:, :3].clone(), (W, H)


def read_cam0_to_world(path: Path) -> dict[int, torch.Tensor]:
    """frame -> T_world_cam (4, 4) float64 of ``cam0_to_world.txt`` (frame + 16 floats a line)."""
    poses = {}
    try:
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if line.strip():
                v = [float(x) for x in line.split()]
                if len(v) != 17:
                    raise ValueError(f"line {n}: {len(v)} numbers, expected frame + 16")
                poses[int(v[0])] = torch.tensor(v[1:], dtype=torch.float64).view(4, 4)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: file is missing") from None
    except ValueError as e:
        raise ValueError(f"{path}: expected '<frame> <16 floats>' lines ({e})") from None
    return poses


def missing_dataset(root: Path, labels_root: Path) -> list[str]:
    """The first missing paths of a KITTI-360 root and its KITTI-360-BEV labels."""
    need = [
        root / "calibration" / "perspective.txt",
        root / "data_2d_raw",
        root / "data_poses",
        labels_root / "metadata_ortho.bin",
        labels_root / "split" / "train.txt",
        labels_root / "split" / "val.txt",
    ]
    return [str(p) for p in need if not p.exists()]


class Kitti360Index:
    """Calibration, poses and SkyEye's label metadata of a KITTI-360 root."""

    def __init__(self, root: str | Path, labels_root: str | Path):
        self.root, self.labels_root = Path(root), Path(labels_root)
        missing = missing_dataset(self.root, self.labels_root)
        if missing:
            raise FileNotFoundError(
                f"KITTI-360 not found at {self.root} (labels at {self.labels_root}): missing "
                f"{missing[:4]}; download data_2d_raw (image_00), data_poses and calibration "
                f"from cvlibs.net/datasets/kitti-360 and SkyEye's KITTI-360-BEV, set "
                f"dataset.root (and dataset.labels_root), or use dataset=synthetic_kitti360"
            )
        self.K, self.size = read_perspective(self.root / "calibration" / "perspective.txt")
        meta_path = self.labels_root / "metadata_ortho.bin"
        try:
            meta = msgpack.unpackb(meta_path.read_bytes(), raw=False, strict_map_key=False)
            self.cat = {d["id"]: list(d["cat"]) for d in meta["images"]}
        except (ValueError, KeyError, TypeError, msgpack.UnpackException) as e:
            raise ValueError(
                f"{meta_path}: expected SkyEye's msgpack metadata with 'images': "
                f"[{{'id', 'cat', ...}}] ({type(e).__name__}: {e})"
            ) from None
        self._poses: dict[str, dict[int, torch.Tensor]] = {}

    def poses(self, seq: str) -> dict[int, torch.Tensor]:
        """frame -> T_world_cam of drive ``seq`` (read once)."""
        if seq not in self._poses:
            self._poses[seq] = read_cam0_to_world(
                self.root / "data_poses" / seq / "cam0_to_world.txt"
            )
        return self._poses[seq]

    def split(self, name: str) -> list[str]:
        """Sample ids of SkyEye's ``split/<name>.txt``."""
        path = self.labels_root / "split" / f"{name}.txt"
        if not path.is_file():
            raise FileNotFoundError(f"{path}: missing (SkyEye's KITTI-360-BEV split files)")
        return [line.strip() for line in path.read_text().splitlines() if line.strip()]


def labelled_ids(labels_root: Path, fraction: float) -> set[str]:
    """SkyEye's labelled training samples for a label fraction (0.01 -> ``train_1.txt``)."""
    pct = fraction * 100
    name = f"{round(pct)}" if pct >= 1 else f"{pct:g}"
    path = Path(labels_root) / "split" / "percentages" / f"train_{name}.txt"
    if not path.is_file():
        raise FileNotFoundError(
            f"{path}: missing; ablation.label_fraction={fraction} reads SkyEye's split file "
            f"for {name} % (SkyEye ships 0.1, 1, 10, 50, 100)"
        )
    return {line.strip() for line in path.read_text().splitlines() if line.strip()}
