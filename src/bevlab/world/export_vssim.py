"""Write the synthetic VS-Sim-like world in bevlab's VS-Sim layout (``bevlab.data.vssim``),
so that the adapter for CARLA data reads the world too:
``python -m bevlab.world.export_vssim [out=DIR] [profile=smoke] [viewpoints=[...]] [tags=old]``.

Each viewpoint is the world generated with that rig (the same towns and drives: a rig
changes only the camera); sequences become ``<split>/<seq_id>`` trajectories. Depth and PV
semantics are encoded as CARLA's sensors write them (24-bit depth, tag in red; with
``tags=old`` truck and car share CARLA's "vehicles" tag), BEV masks keep the world's ids.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from bevlab.formats import carla
from bevlab.formats.encodings import decode_depth, read_png, write_png
from bevlab.formats.files import atomic_write_bytes
from bevlab.geometry.pose import invert
from bevlab.world.generate import cache_root, generate
from bevlab.world.schemes import IGNORE
from bevlab.world.spec import DatasetSpec

# VS-Sim class -> the CARLA tag the exporter writes for it
CLASS_TO_TAG = {
    "road": "road", "sidewalk": "sidewalk", "building": "building", "wall": "wall",
    "vegetation": "vegetation", "terrain": "terrain", "person": "pedestrian",
    "two_wheeler": "motorcycle", "car": "car", "truck": "truck",
}  # fmt: skip


def tag_ids(pv_classes: list[str], tags: str) -> np.ndarray:
    """(256,) uint8: the world's PV id -> CARLA tag id (unlabeled for ignore)."""
    names = carla.TAGS[tags]
    out = np.zeros(256, np.uint8)
    for i, c in enumerate(pv_classes):
        tag = CLASS_TO_TAG[c]
        if tag not in names:  # old tags: every vehicle is "vehicles"
            tag = "vehicles" if c in ("car", "truck", "two_wheeler") else "unlabeled"
        out[i] = names.index(tag)
    return out


def export(
    world: dict,
    cache_dir: str,
    out: Path,
    viewpoints: list[str],
    tags: str = "new",
    workers: int = 2,
) -> Path:
    out = Path(out)
    splits: dict[str, list[str]] = {}
    bev = None
    cams = {}
    for rig in viewpoints:
        spec = DatasetSpec.from_dict({**world, "rig": rig, "rig_sampler": None})
        root = cache_root(cache_dir, spec)
        generate(spec, root, workers=workers)
        view = rig.removeprefix("vssim_")
        for split in spec.splits:
            for meta_file in sorted((root / split).glob("*/meta.json")):
                meta = json.loads(meta_file.read_text())
                src, traj = meta_file.parent, f"{split}/{meta['seq_id']}"
                if traj not in splits.setdefault(split, []):
                    splits[split].append(traj)
                T_bev_cam = torch.tensor(meta["T_bev_cam"], dtype=torch.float64)
                cams[view] = {**carla.from_camera_pose(T_bev_cam), "width": meta["rig"]["width"],
                              "height": meta["rig"]["height"], "fov": meta["rig"]["hfov"],
                              "K": meta["K"]}  # fmt: skip
                bev = {**{k: meta["grid"][k] for k in ("x", "y", "resolution")},
                       "classes": meta["bev_classes"]}  # fmt: skip
                lut = tag_ids(meta["pv_classes"], tags)
                dst = out / traj / view
                for k in range(len(meta["frames"])):
                    name = f"{k:06d}.png"
                    write_png(dst / "rgb" / name, read_png(src / "rgb" / name))
                    d = decode_depth(read_png(src / "depth" / name), meta["depth_scale"])
                    write_png(dst / "depth" / name, carla.encode_depth(d))
                    sem = read_png(src / "semantics" / name)
                    red = np.where(sem == IGNORE, 0, lut[sem]).astype(np.uint8)
                    write_png(dst / "semantic" / name, np.stack([red, red * 0, red * 0], -1))
                    write_png(dst / "bev" / name, read_png(src / "bev" / name))
                poses = [
                    carla.from_pose(torch.tensor(f["T_world_cam"], dtype=torch.float64)
                                    @ invert(T_bev_cam)) | {"time": f["time"]}
                    for f in meta["frames"]
                ]  # fmt: skip
                pose_file = out / traj / "poses.json"
                if not pose_file.is_file():
                    atomic_write_bytes(pose_file, json.dumps(poses, indent=1).encode())
    for split, trajs in splits.items():
        atomic_write_bytes(out / "splits" / f"{split}.txt", ("\n".join(trajs) + "\n").encode())
    atomic_write_bytes(out / "bev.json", json.dumps(bev, indent=1).encode())
    atomic_write_bytes(out / "viewpoints.json", json.dumps(cams, indent=1).encode())
    return out


def main() -> None:
    import hydra
    from omegaconf import OmegaConf

    @hydra.main(version_base="1.3", config_path="../conf", config_name="export_vssim")
    def run(cfg) -> None:
        world = OmegaConf.to_container(cfg.dataset.world, resolve=True)
        out = export(world, cfg.paths.cache_dir, Path(cfg.out), list(cfg.viewpoints), cfg.tags,
                     cfg.workers)  # fmt: skip
        print(f"VS-Sim layout written: {out}")

    run()


if __name__ == "__main__":
    main()
