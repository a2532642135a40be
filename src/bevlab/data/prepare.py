"""Dataset preparation: ``python -m bevlab.data.prepare <command> ...``.

Commands:
    depth   Metric3D v2 z-depth of every CAM_FRONT frame (keyframes and sweeps) of a
            nuScenes root, into ``<root>/bevlab/depth/<name>/`` in a format stated in its
            ``meta.json`` (``bevlab.data.depth_store``); resumable: frames already stored
            are skipped, so rerunning the same command continues.

Not built yet: PON label generation, PV pseudolabel import, KITTI-360.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rich.progress import Progress

from bevlab.data.depth_store import FORMATS, DepthStore
from bevlab.data.nuscenes import NuScenesIndex, missing_dataset
from bevlab.data.prepare_depth import load_metric3d, predict_depth, read_rgb


def depth(a: argparse.Namespace) -> int:
    root = Path(a.root)
    missing = missing_dataset(root, a.version)
    if missing:
        raise SystemExit(f"nuScenes not found at {root}: missing {missing[:4]}")
    folder = root / "bevlab" / "depth" / a.name
    provenance = {"model": a.model, "checkpoint": Path(a.checkpoint).name}
    wanted = {"format": a.format, **({"scale": a.scale} if a.format == "png_uint16" else {})}
    store = None
    if (folder / "meta.json").is_file():  # resuming: the folder must hold the same depth
        store = DepthStore(folder)
        stated = {k: store.meta.get(k) for k in {**wanted, **provenance}}
        if stated != {**wanted, **provenance}:
            raise SystemExit(
                f"{folder / 'meta.json'}: this folder holds {stated}; the command asks for "
                f"{ {**wanted, **provenance} } (use another --name, or remove the folder)"
            )
    frames = [f for fs in NuScenesIndex(root, a.version).scenes.values() for f in fs]
    todo = [f for f in frames if store is None or not store.path(f.token).is_file()]
    print(f"{len(frames)} CAM_FRONT frames, {len(frames) - len(todo)} already in {folder}")
    if not todo:
        return 0
    net = load_metric3d(a.hub, a.model, a.checkpoint)  # before any file is written
    if store is None:
        store = DepthStore.create(folder, a.format, a.scale, **provenance)
    with Progress() as bar:
        task = bar.add_task("depth", total=len(todo))
        for f in todo:
            rgb = read_rgb(root / f.filename)
            if (rgb.shape[1], rgb.shape[0]) != tuple(f.size):
                raise SystemExit(
                    f"{root / f.filename}: {rgb.shape[1]}x{rgb.shape[0]}, but calibrated_sensor is for {f.size}"
                )
            store.write(f.token, predict_depth(net, rgb, float(f.K[0, 0])))
            bar.advance(task)
    print(json.dumps({"stored": len(todo), "folder": str(folder)}))
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m bevlab.data.prepare", description=__doc__.split("\n")[0]
    )
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("depth", help="Metric3D v2 depth of every nuScenes CAM_FRONT frame")
    d.add_argument(
        "--root", required=True, help="nuScenes root (the folder with v1.0-*/, samples/, sweeps/)"
    )
    d.add_argument("--version", default="v1.0-trainval")
    d.add_argument("--hub", required=True, help="local clone of YvanYin/Metric3D (has hubconf.py)")
    d.add_argument("--checkpoint", required=True, help="local Metric3D checkpoint (.pth)")
    d.add_argument(
        "--model",
        default="metric3d_vit_small",
        help="hubconf entry (metric3d_vit_small|large|giant2)",
    )
    d.add_argument(
        "--name", default="metric3d", help="the depth source name (dataset.depth_source)"
    )
    d.add_argument("--format", default="npy_float16", choices=FORMATS)
    d.add_argument("--scale", type=float, default=256.0, help="value per metre (png_uint16 only)")
    a = p.parse_args(argv)
    return depth(a)


if __name__ == "__main__":
    raise SystemExit(main())
