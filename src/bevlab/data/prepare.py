"""Dataset preparation: ``python -m bevlab.data.prepare <command> ...``.

Commands:
    depth   Metric3D v2 z-depth of every frame RendBEV may render: every CAM_FRONT frame
            (keyframes and sweeps) of a nuScenes root, or every posed front-camera frame
            of a KITTI-360 root (``--dataset kitti360``), into ``<root>/bevlab/depth/<name>/``
            in a format stated in its ``meta.json`` (``bevlab.data.depth_store``);
            resumable: frames already stored are skipped, so rerunning the same command
            continues. ``--source lidar`` (nuScenes): instead, the sparse z-depth of the
            LIDAR_TOP sweep nearest in time projected into the camera (``bevlab.data.lidar``;
            no network; folder ``lidar``, ``dataset.depth_source=lidar``).

    nuscenes_labels
            PON's BEV labels of every CAM_FRONT keyframe of a nuScenes root from the map
            expansion, the boxes and the LiDAR (``bevlab.data.pon_labels``: bit for bit
            PON's script, ``--fill convex``, or with its unmerged fillPoly fix, ``--fill
            poly``), into ``<root>/bevlab/pon_labels/`` (``--out``, whose ``meta.json``
            states the fill); ``--workers`` processes, a progress bar, resumable (labels
            already written are skipped).

    pv      Import a folder of PV (pseudo)label PNGs with a class map into
            ``<root>/bevlab/pv/<name>/`` (``bevlab.data.prepare_pv``), checked frame by
            frame; resumable; frames without a label are listed (exit 1).

KITTI-360's BEV labels are SkyEye's KITTI-360-BEV and its PV pseudolabels S4C's, both read
as downloaded.

Bad input (a missing file or dataset, a folder of another format, a class map that does not
fit) stops with one line on stderr naming the file and what was expected, and exit 2; what
was written before it is kept, so the same command resumes once the input is fixed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

from rich.progress import Progress

from bevlab.data.depth_store import FORMATS, DepthStore
from bevlab.data.kitti360_index import image_path, read_cam0_to_world, read_perspective
from bevlab.data.lidar import frame_depth, lidar_frames
from bevlab.data.nuscenes import PON_CLASSES, NuScenesIndex, missing_dataset, not_found
from bevlab.data.prepare_depth import load_metric3d, predict_depth
from bevlab.data.prepare_pv import PVFrame, check_class_map, import_pv
from bevlab.formats.encodings import read_rgb, write_png
from bevlab.formats.files import atomic_write_bytes
from bevlab.lifetime import die_with_parent
from bevlab.world.schemes import SKYEYE_CLASSES


@dataclass
class FrameImage:
    """A frame to prepare and its image."""

    key: str  # the frame's key in a depth or PV folder
    image: Path
    fx: float  # focal length (px) at the native image size
    size: tuple[int, int]  # native (W, H)


def nuscenes_frames(root: Path, version: str) -> list[FrameImage]:
    """Every CAM_FRONT sample_data frame (keyframes and sweeps)."""
    missing = missing_dataset(root, version)
    if missing:
        raise FileNotFoundError(not_found(root, version, missing, "--version"))
    frames = [f for fs in NuScenesIndex(root, version).scenes.values() for f in fs]
    return [FrameImage(f.token, root / f.filename, float(f.K[0, 0]), f.size) for f in frames]


def kitti360_frames(root: Path) -> list[FrameImage]:
    """Every rectified cam0 frame with a pose, of every drive in ``data_poses/``."""
    calib = root / "calibration" / "perspective.txt"
    drives = sorted((root / "data_poses").glob("*/cam0_to_world.txt"))
    if not calib.is_file() or not drives:
        raise FileNotFoundError(
            f"KITTI-360 not found at {root}: expected {calib} and data_poses/<drive>/cam0_to_world.txt"
        )
    K, size = read_perspective(calib)
    out = []
    for poses in drives:
        seq = poses.parent.name
        for f in sorted(read_cam0_to_world(poses)):
            key, image = f"{seq}/{f:010d}", image_path(root, seq, f)
            out.append(FrameImage(key, image, float(K[0, 0]), size))
    return out


def depth(a: argparse.Namespace) -> int:
    root = Path(a.root)
    wanted = {"format": a.format, **({"scale": a.scale} if a.format == "png_uint16" else {})}
    if a.source == "lidar":
        if a.dataset != "nuscenes":
            raise ValueError("--source lidar: nuScenes' LIDAR_TOP only (KITTI-360's is not read)")
        missing = missing_dataset(root, a.version)
        if missing:
            raise FileNotFoundError(not_found(root, a.version, missing, "--version"))
        frames = lidar_frames(root, a.version)
        provenance = {"model": "lidar", "source": "LIDAR_TOP, nearest sweep in time"}
        folder = root / "bevlab" / "depth" / (a.name or "lidar")
        return store_depth(folder, frames, wanted, provenance, lambda: frame_depth)
    if not a.hub or not a.checkpoint:
        raise ValueError("--source metric3d needs --hub <Metric3D clone> and --checkpoint <.pth>")
    frames = nuscenes_frames(root, a.version) if a.dataset == "nuscenes" else kitti360_frames(root)
    folder = (
        root / "bevlab" / "depth" / (a.name or "metric3d_" + a.model.removeprefix("metric3d_vit_"))
    )
    provenance = {"model": a.model, "checkpoint": Path(a.checkpoint).name}

    def metric3d():
        net = load_metric3d(a.hub, a.model, a.checkpoint)

        def predict(f: FrameImage):
            rgb = read_rgb(f.image)
            if (rgb.shape[1], rgb.shape[0]) != tuple(f.size):
                raise ValueError(
                    f"{f.image}: {rgb.shape[1]}x{rgb.shape[0]}, but the calibration is for {f.size}"
                )
            return predict_depth(net, rgb, f.fx)

        return predict

    return store_depth(folder, frames, wanted, provenance, metric3d)


def store_depth(folder: Path, frames: list, wanted: dict, provenance: dict, source) -> int:
    """Write the depth of every frame (``.key``) not yet in ``folder``; ``source()`` gives
    the function frame -> (H, W) metres, made (a network loaded) only when there is work
    and before any file is written. A folder that holds other depth is refused."""
    store = None
    if (folder / "meta.json").is_file():  # resuming: the folder must hold the same depth
        store = DepthStore(folder)
        stated = {k: store.meta.get(k) for k in {**wanted, **provenance}}
        if stated != {**wanted, **provenance}:
            raise ValueError(
                f"{folder / 'meta.json'}: this folder holds {stated}; the command asks for "
                f"{ {**wanted, **provenance} } (use another --name, or remove the folder)"
            )
    todo = [f for f in frames if store is None or not store.path(f.key).is_file()]
    print(f"{len(frames)} frames, {len(frames) - len(todo)} already in {folder}")
    if not todo:
        return 0
    depth_of = source()
    if store is None:
        store = DepthStore.create(folder, wanted["format"], wanted.get("scale"), **provenance)
    with Progress() as bar:
        task = bar.add_task("depth", total=len(todo))
        for f in todo:
            store.write(f.key, depth_of(f))
            bar.advance(task)
    print(json.dumps({"stored": len(todo), "folder": str(folder)}))
    return 0


_LAYERS: dict = {}  # location -> map layers, per worker process


def _pon_labels():
    """``bevlab.data.pon_labels``, whose shapely and OpenCV only label generation needs."""
    try:
        from bevlab.data import pon_labels
    except ImportError as e:
        raise ValueError(
            f"nuscenes_labels needs shapely and OpenCV ({e}): pip install 'bevlab[nuscenes-labels]'"
        ) from None
    return pon_labels


def _label_one(root: Path, out: Path, job, fill: str) -> str:
    pon = _pon_labels()
    if job.location not in _LAYERS:
        _LAYERS[job.location] = pon.map_layers(root, job.location)
    write_png(out / f"{job.token}.png", pon.make_labels(job, _LAYERS[job.location], fill))
    return job.token


def nuscenes_labels(a: argparse.Namespace) -> int:
    pon = _pon_labels()
    root = Path(a.root)
    missing = missing_dataset(root, a.version)
    if missing:
        raise FileNotFoundError(not_found(root, a.version, missing, "--version"))
    out = Path(a.out) if a.out else root / "bevlab" / "pon_labels"
    meta = {"made_by": "bevlab.data.pon_labels (PON's make_nuscenes_labels)", "fill": a.fill}
    if (out / "meta.json").is_file():  # resuming: the folder must hold labels made alike
        held = json.loads((out / "meta.json").read_text())
        if held.get("fill") != a.fill:
            raise ValueError(
                f"{out / 'meta.json'}: this folder holds labels made with --fill "
                f"{held.get('fill')}; the command asks for --fill {a.fill} (use another --out)"
            )
    jobs = pon.label_jobs(root, a.version)
    for loc in sorted({j.location for j in jobs}):
        pon.map_path(root, loc)  # every map is there before any work
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out / "meta.json", json.dumps(meta, indent=1).encode())
    todo = [j for j in jobs if not (out / f"{j.token}.png").is_file()]
    print(f"{len(jobs)} CAM_FRONT keyframes, {len(jobs) - len(todo)} already in {out}")
    with Progress() as bar:
        task = bar.add_task("labels", total=len(todo))
        if a.workers <= 1:
            for j in todo:
                _label_one(root, out, j, a.fill)
                bar.advance(task)
        else:
            # spawn, not fork: a fork of a process whose torch thread pools run can deadlock
            with ProcessPoolExecutor(
                a.workers,
                mp_context=get_context("spawn"),
                initializer=die_with_parent,
                initargs=(os.getpid(),),
            ) as pool:
                for f in as_completed(
                    [pool.submit(_label_one, root, out, j, a.fill) for j in todo]
                ):
                    f.result()
                    bar.advance(task)
    print(json.dumps({"written": len(todo), "folder": str(out)}))
    return 0


def pv(a: argparse.Namespace) -> int:
    root = Path(a.root)
    frames = nuscenes_frames(root, a.version) if a.dataset == "nuscenes" else kitti360_frames(root)
    bev = list(PON_CLASSES) if a.dataset == "nuscenes" else list(SKYEYE_CLASSES)
    class_map = check_class_map(Path(a.classes), bev, multilabel=a.dataset == "nuscenes")
    wanted = [PVFrame(f.image.stem if a.dataset == "nuscenes" else f.key, f.key) for f in frames]
    dest = root / "bevlab" / "pv" / a.name
    done, missing = import_pv(wanted, Path(a.source), dest, class_map, a.dataset)
    print(
        json.dumps(
            {"frames": len(wanted), "imported": done, "missing": len(missing), "folder": str(dest)}
        )
    )
    if missing:
        print(f"no label in {a.source} for {len(missing)} frame(s), e.g. {missing[:4]}")
        return 1
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m bevlab.data.prepare", description=__doc__.split("\n")[0]
    )
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("depth", help="Metric3D v2 (or LiDAR) depth of every frame of a dataset")
    d.add_argument("--dataset", default="nuscenes", choices=("nuscenes", "kitti360"))
    d.add_argument(
        "--root",
        required=True,
        help="dataset root (nuScenes: v1.0-*/, samples/, sweeps/; KITTI-360: calibration/, "
        "data_2d_raw/, data_poses/)",
    )
    d.add_argument("--version", default="v1.0-trainval", help="nuScenes version")
    d.add_argument(
        "--source",
        default="metric3d",
        choices=("metric3d", "lidar"),
        help="metric3d: Metric3D v2 on each image (the thesis'); lidar: nuScenes' LIDAR_TOP "
        "sweep nearest in time projected into the camera, sparse, no network (bevlab.data.lidar)",
    )
    d.add_argument("--hub", help="metric3d: local clone of YvanYin/Metric3D (has hubconf.py)")
    d.add_argument("--checkpoint", help="metric3d: local Metric3D checkpoint (.pth)")
    d.add_argument(
        "--model",
        default="metric3d_vit_giant2",
        help="hubconf entry (metric3d_vit_small|large|giant2; the thesis: giant2, small in "
        "its depth ablation)",
    )
    d.add_argument(
        "--name",
        default=None,
        help="the depth source name (dataset.depth_source); default metric3d_<size>, e.g. "
        "metric3d_giant2, or lidar",
    )
    d.add_argument("--format", default="npy_float16", choices=FORMATS)
    d.add_argument("--scale", type=float, default=256.0, help="value per metre (png_uint16 only)")
    n = sub.add_parser("nuscenes_labels", help="PON's BEV labels of every CAM_FRONT keyframe")
    n.add_argument("--root", required=True, help="nuScenes root (v1.0-*/, samples/, maps/)")
    n.add_argument("--version", default="v1.0-trainval")
    n.add_argument("--out", default=None, help="default <root>/bevlab/pon_labels")
    n.add_argument("--workers", type=int, default=2, help="processes")
    n.add_argument(
        "--fill",
        default="convex",
        choices=("convex", "poly"),
        help="how footprints are filled: convex = cv2.fillConvexPoly, what PON's released "
        "script does (published numbers); poly = cv2.fillPoly, PON's unmerged fix, right for "
        "non-convex drivable areas",
    )
    v = sub.add_parser("pv", help="import PV (pseudo)label PNGs with a class map")
    v.add_argument("--dataset", default="nuscenes", choices=("nuscenes", "kitti360"))
    v.add_argument("--root", required=True, help="dataset root")
    v.add_argument("--version", default="v1.0-trainval", help="nuScenes version")
    v.add_argument("--from", dest="source", required=True, help="folder of label PNGs")
    v.add_argument(
        "--classes", required=True, help='class map: {"classes": [...], "to_bev": {...}}'
    )
    v.add_argument("--name", default="pseudo", help="the PV source name (dataset.pv_source)")
    a = p.parse_args(argv)
    try:
        return {"depth": depth, "nuscenes_labels": nuscenes_labels, "pv": pv}[a.command](a)
    except (OSError, ValueError, KeyError) as e:  # bad input: one line, like argparse's errors
        print(f"{p.prog} {a.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
