"""nuScenes read in its native layout (v1.0-trainval / v1.0-mini): CAM_FRONT sequences,
poses, PON's BEV labels, and precomputed depth and PV labels for RendBEV
(``NuScenesSequences``), and its datamodule (``NuScenesDataModule``).

Layout (docs/formats.md, "nuScenes"): ``<root>/<version>/*.json`` (the devkit's tables; this
module reads scene, sample, sample_data, calibrated_sensor, ego_pose and sensor directly,
without the devkit), images under ``<root>/samples|sweeps/CAM_FRONT/``. Beside them, in
bevlab's own folders:

- ``<labels_root>/<sample_data token>.png``: PON's BEV labels (14 classes bit-packed in a
  16-bit PNG, bit 14 invalid), one per CAM_FRONT keyframe;
- ``<root>/bevlab/depth/<source>/<sample_data token>.png|.npy``: precomputed z-depth in
  the format its ``meta.json`` states (``bevlab.data.depth_store``: 16-bit PNG with a
  scale, or float16 .npy); any resolution;
- ``<root>/bevlab/pv/<source>/<sample_data token>.png``: PV labels (uint8 ids, 255 ignore),
  ``<source>/classes.json`` = ``{"classes": [names], "to_bev": {name: [BEV classes]}}``.

Frames and conventions: PON's grid lives in the camera frame (x right, y down, z forward),
so the BEV frame here is the camera frame with its axes renamed (BEV x = camera z,
BEV y = -camera x, BEV z = -camera y; origin at the camera): ``T_bev_cam`` is that fixed
permutation, and the grid's z band is relative to the camera (PON's y in [-2, 4] is BEV z
in [-4, 2]). ``T_world_cam = T_global_ego (ego_pose) @ T_ego_cam (calibrated_sensor)``,
quaternions (w, x, y, z), composed in float64 (global coordinates are kilometres) and made
relative to the reference frame before float32. A sequence is one scene's CAM_FRONT sample_data in time order
(keyframes and sweeps); reference frames are the keyframes. Target offsets count
keyframes (``target_frames="keyframes"``, 2 Hz: t+6 is 3 s ahead, the rate the thesis'
depth was computed at) or every sample_data frame (``"all"``, ~12 Hz: t+6 is 0.5 s
ahead), clipped at the scene's ends.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from bevlab.data.datamodule import BEVDataModule
from bevlab.data.depth_store import DepthStore
from bevlab.data.frames import ReferenceFrames, TargetConfig, target_frames
from bevlab.data.pv_labels import multilabel_lut, read_class_map
from bevlab.data.required import missing_files, require_all
from bevlab.formats.encodings import decode_multilabel, read_png, read_rgb
from bevlab.geometry import BEVGrid, from_quaternion, scale_intrinsics

TABLES = ("scene", "sample", "sample_data", "calibrated_sensor", "ego_pose", "sensor")
PON_CLASSES = (
    "drivable_area", "ped_crossing", "walkway", "carpark", "car", "truck", "bus", "trailer",
    "construction_vehicle", "pedestrian", "motorcycle", "bicycle", "traffic_cone", "barrier",
)  # fmt: skip
TARGET_RATES = ("keyframes", "all")  # what target offsets count (dataset.target_frames)
SEMI_BEVSEG_KEYFRAMES = 40  # label fractions count keyframes of a 40-keyframe scene
# camera (x right, y down, z forward) -> PON BEV (x forward, y left, z up)
T_BEV_CAM = torch.tensor(
    [[0.0, 0.0, 1.0, 0.0], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)


PON_EXTENTS = (-25.0, 1.0, 25.0, 50.0)  # PON's map_extents: camera x1, z1, x2, z2 (m)
PON_RESOLUTION = 0.25  # m per cell (PON's map_resolution)
# PON's mask cell (r, c) is the point camera x = x1 + c res, z = z1 + r res (its labels are
# rasterised on those points, bevlab.data.pon_labels): the grid's cell centres sit there,
# half a cell from a grid whose cells start at 1 m and at 25 m
PON_GRID = BEVGrid(
    x=(PON_EXTENTS[1] - PON_RESOLUTION / 2, PON_EXTENTS[3] - PON_RESOLUTION / 2),
    y=(-PON_EXTENTS[0] + PON_RESOLUTION / 2, -PON_EXTENTS[2] + PON_RESOLUTION / 2),
    resolution=PON_RESOLUTION,
    z=(-4.0, 2.0),
)


def pon_scenes(split: str) -> list[str]:
    """PON's train or val scene names (shipped as data, see ``data/splits/``)."""
    text = resources.files("bevlab.data").joinpath(f"splits/nuscenes_pon_{split}.txt").read_text()
    return [s for s in text.split() if s.startswith("scene-")]


def missing_dataset(root: Path, version: str, channel: str = "CAM_FRONT") -> list[str]:
    """The first missing paths of a nuScenes root (empty when it looks complete)."""
    need = [root / version / f"{t}.json" for t in TABLES] + [root / "samples" / channel]
    return [str(p) for p in need if not p.exists()]


def not_found(root: Path, version: str, missing: list[str], key: str) -> str:
    """The message for an incomplete root: what is missing, and the versions that are on
    disk when ``version`` is not (``key`` names the setting that picks it)."""
    on_disk = sorted(
        p.parent.name
        for p in Path(root).glob("v1.0-*/sample_data.json")
        if p.parent.name != version
    )
    hint = f"; this root holds {', '.join(on_disk)}: set {key}={on_disk[0]}" if on_disk else ""
    return f"nuScenes not found at {root} (version {version}): missing {missing[:4]}{hint}"


def read_table(root: Path, version: str, name: str) -> list[dict]:
    """The rows of ``<root>/<version>/<name>.json``."""
    path = Path(root) / version / f"{name}.json"
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"{path}: unreadable nuScenes table ({e})") from None


def record_pose(record: dict) -> torch.Tensor:
    """T (4, 4) float64 of a calibrated_sensor, ego_pose or sample_annotation record: its
    rotation (w, x, y, z) and translation (global metres: float64, as they are km from the
    map origin; float32 keeps ~0.25 mm there)."""
    q, t = (torch.tensor(record[k], dtype=torch.float64) for k in ("rotation", "translation"))
    return from_quaternion(q, t)


@dataclass
class Frame:
    token: str
    filename: str
    key: bool
    T_world_cam: torch.Tensor  # (4, 4) float64
    K: torch.Tensor  # (3, 3) at the native image size
    size: tuple[int, int]  # native (W, H)
    time: float = 0.0  # seconds (sample_data timestamp)


class NuScenesIndex:
    """The CAM_FRONT frames of every scene of a nuScenes version, in time order."""

    def __init__(
        self, root: str | Path, version: str = "v1.0-trainval", channel: str = "CAM_FRONT"
    ):
        self.root, self.version = Path(root), version
        missing = missing_dataset(self.root, version, channel)
        if missing:
            raise FileNotFoundError(
                not_found(self.root, version, missing, "dataset.version")
                + "; download it from nuscenes.org and set dataset.root, or use "
                "dataset=synthetic_nuscenes"
            )
        t = {n: read_table(self.root, version, n) for n in TABLES}
        sensors = {s["token"] for s in t["sensor"] if s["channel"] == channel}
        calib = {c["token"]: c for c in t["calibrated_sensor"] if c["sensor_token"] in sensors}
        ego = {e["token"]: e for e in t["ego_pose"]}
        scene_of = {s["token"]: s["scene_token"] for s in t["sample"]}
        names = {s["token"]: s["name"] for s in t["scene"]}
        by_scene: dict[str, list[dict]] = {}
        for sd in t["sample_data"]:
            if sd["calibrated_sensor_token"] in calib:
                by_scene.setdefault(names[scene_of[sd["sample_token"]]], []).append(sd)
        self.scenes: dict[str, list[Frame]] = {}
        for name, sds in sorted(by_scene.items()):
            sds.sort(key=lambda sd: sd["timestamp"])
            self.scenes[name] = [self._frame(sd, calib, ego) for sd in sds]

    @staticmethod
    def _frame(sd: dict, calib: dict, ego: dict) -> Frame:
        c, e = calib[sd["calibrated_sensor_token"]], ego[sd["ego_pose_token"]]
        T_ego_cam, T_world_ego = record_pose(c), record_pose(e)
        return Frame(
            sd["token"],
            sd["filename"],
            bool(sd["is_key_frame"]),
            T_world_ego @ T_ego_cam,
            torch.tensor(c["camera_intrinsic"], dtype=torch.float32),
            (int(sd["width"]), int(sd["height"])),
            sd["timestamp"] / 1e6,
        )


@dataclass
class NuScenesSequences(ReferenceFrames):
    """Samples of one PON split (batch keys as ``SyntheticSequences``). ``size`` is the
    (W, H) images are resized to, with K scaled; depth and PV labels are resized (nearest)
    to it too."""

    nusc: NuScenesIndex
    split: str
    labels_root: Path
    size: tuple[int, int] = (896, 448)
    targets: TargetConfig = field(default_factory=TargetConfig)
    load_bev: bool = True
    with_targets: bool = True
    depth_source: str = "metric3d_giant2"
    pv_source: str = "pseudo"
    seed: int = 0
    on_error: str = "stop"
    scenes: list[str] | None = None
    target_images: bool = False  # tgt_image (S, 3, H, W) with the targets
    target_frames: str = "keyframes"  # keyframes | all: what target offsets count

    def __post_init__(self) -> None:
        if self.target_frames not in TARGET_RATES:
            raise ValueError(
                f"dataset.target_frames: expected one of {TARGET_RATES}, got '{self.target_frames}'"
            )
        wanted = self.scenes if self.scenes is not None else pon_scenes(self.split)
        self.labels_root = Path(self.labels_root)
        self.index = [
            (s, k)
            for s in wanted
            if s in self.nusc.scenes
            for k, f in enumerate(self.nusc.scenes[s])
            if f.key
        ]
        if not self.index:
            raise FileNotFoundError(
                f"nuScenes at {self.nusc.root}: no CAM_FRONT keyframes of the PON {self.split} "
                f"scenes (e.g. {wanted[:3]}) in version {self.nusc.version}"
            )
        bevlab = self.nusc.root / "bevlab"
        self.depth_dir = bevlab / "depth" / self.depth_source
        self.pv_dir = bevlab / "pv" / self.pv_source
        if self.with_targets and self.targets.pv_source == "gt":
            raise ValueError(
                "ablation.targets.pv_source=gt: nuScenes has no perspective-view semantic "
                "ground truth; use pseudo (dataset.pv_source names the labels)"
            )
        prepare = f"python -m bevlab.data.prepare {{}} --root {self.nusc.root} --version {self.nusc.version}"
        problems = [missing_files(
            f"images in {self.nusc.root}", self.image_files(),
            "download nuScenes' samples/ and sweeps/ (CAM_FRONT) into dataset.root",
        )]  # fmt: skip
        if self.load_bev:
            out = "" if self.labels_root == bevlab / "pon_labels" else f" --out {self.labels_root}"
            problems.append(missing_files(
                f"PON BEV labels in {self.labels_root} (dataset.labels_root)",
                [self.labels_root / f"{self.nusc.scenes[s][k].token}.png" for s, k in self.index],
                prepare.format("nuscenes_labels")
                + out
                + ", or set dataset.labels_root to the folder of labels made by PON's script",
            ))  # fmt: skip
        if self.with_targets:
            frames = sorted({t.token for t in self._target_frames()})
            how = {
                "depth": prepare.format("depth") + " --hub <Metric3D clone> --checkpoint <.pth> "
                f"--name {self.depth_source} (or --source lidar --name {self.depth_source})",
                "pv": prepare.format("pv")
                + f" --from <label PNGs> --classes <map.json> --name {self.pv_source}",
            }
            for d, what in ((self.depth_dir, "depth"), (self.pv_dir, "pv")):
                if not d.is_dir():
                    problems.append(
                        f"{d}: no precomputed {what} for RendBEV (one file per sample_data "
                        f"token); {how[what]}"
                    )
            if self.depth_dir.is_dir():
                self.depth = DepthStore(self.depth_dir)
                problems.append(missing_files(
                    f"depth in {self.depth_dir}", [self.depth.path(t) for t in frames],
                    how["depth"],
                ))  # fmt: skip
            if self.pv_dir.is_dir():
                where = self.pv_dir / "classes.json"
                classes, to_bev = read_class_map(where)
                self._lut, self._pv_ok = multilabel_lut(classes, to_bev, PON_CLASSES, str(where))
                problems.append(missing_files(
                    f"PV labels in {self.pv_dir}", [self.pv_dir / f"{t}.png" for t in frames],
                    how["pv"],
                ))  # fmt: skip
        require_all(problems)

    def image_files(self) -> list[Path]:
        """The images the samples read: reference frames, and targets with target_images."""
        paths = {self.nusc.root / self.nusc.scenes[s][k].filename for s, k in self.index}
        if self.with_targets and self.target_images:
            paths |= {self.nusc.root / t.filename for t in self._target_frames()}
        return sorted(paths)

    def targets_of(self, scene: str, k: int) -> list[int]:
        """The target frames (indices into the scene's frames) of reference frame ``k``:
        its offsets counted in keyframes or in all frames (``target_frames``), clipped at
        the scene's ends."""
        frames = self.nusc.scenes[scene]
        steps = (
            [j for j, f in enumerate(frames) if f.key]
            if self.target_frames == "keyframes"
            else list(range(len(frames)))
        )
        at = steps.index(k)
        return [steps[min(max(at + o, 0), len(steps) - 1)] for o in self.targets.offsets]

    def _target_frames(self) -> list[Frame]:
        """Every frame a sample renders into."""
        return [self.nusc.scenes[s][j] for s, k in self.index for j in self.targets_of(s, k)]

    def _resized(self, path: Path) -> np.ndarray:
        """A label PNG resized (nearest) to ``size``."""
        return np.array(Image.fromarray(read_png(path)).resize(self.size, Image.NEAREST))

    def _image(self, f: Frame) -> torch.Tensor:
        rgb = read_rgb(self.nusc.root / f.filename, self.size)
        return torch.from_numpy(rgb).permute(2, 0, 1).float() / 255.0

    def _load(self, i: int) -> dict:
        scene, t = self.index[i]
        frames = self.nusc.scenes[scene]
        f = frames[t]
        W, H = self.size
        K = scale_intrinsics(f.K, W / f.size[0], H / f.size[1])
        T_world = torch.stack([g.T_world_cam for g in frames])  # float64
        T_world = (torch.linalg.inv(T_world[t]) @ T_world).float()  # relative to frame t
        out = {
            "image": self._image(f),
            "K": K,
            "T_bev_cam": T_BEV_CAM.clone(),
            "meta": {"seq_id": scene, "frame": t, "token": f.token},
        }
        if self.with_targets:
            tgt = self.targets_of(scene, t)

            def depth_of(k: int) -> torch.Tensor:
                return self.depth.read(frames[k].token, self.size)

            def pv_of(k: int) -> tuple[torch.Tensor, torch.Tensor]:
                ids = torch.from_numpy(self._resized(self.pv_dir / f"{frames[k].token}.png")).long()
                return self._lut[ids].permute(2, 0, 1), self._pv_ok[ids]

            g = torch.Generator().manual_seed(self.seed * 1_000_003 + i)
            times = torch.tensor([fr.time for fr in frames], dtype=torch.float64)
            image_of = (lambda k: self._image(frames[k])) if self.target_images else None
            out.update(
                target_frames(self.targets, T_world, t, tgt, K, depth_of, pv_of, g, times, image_of)
            )
        if self.load_bev:
            path = self.labels_root / f"{f.token}.png"
            labels, valid = decode_multilabel(read_png(path), len(PON_CLASSES), path)
            out.update(bev_target=labels, bev_valid=valid)
        return out


class NuScenesDataModule(BEVDataModule):
    """nuScenes in its native layout (``bevlab.data.nuscenes``): PON's train/val scenes,
    Semi-BEVseg's label fractions (the first int(p * 40) keyframes of each scene); the
    test split is PON's val."""

    frames_per_sequence = SEMI_BEVSEG_KEYFRAMES

    def __init__(
        self,
        root: str,
        version: str = "v1.0-trainval",
        labels_root: str | None = None,
        size: tuple[int, int] = (896, 448),
        depth_source: str = "metric3d_giant2",
        pv_source: str = "pseudo",
        target_frames: str = "keyframes",
        **kwargs,
    ):
        super().__init__(**kwargs)
        grid = self.grid
        if grid is not None and (grid.x, grid.y, grid.resolution) != (
            PON_GRID.x,
            PON_GRID.y,
            PON_GRID.resolution,
        ):
            raise ValueError(
                f"dataset.grid: PON's labels are x {list(PON_GRID.x)}, y {list(PON_GRID.y)} at "
                f"{PON_GRID.resolution} m (cell centres on PON's cell points, "
                f"bevlab.data.pon_labels); got x {list(grid.x)}, y {list(grid.y)} at "
                f"{grid.resolution} m"
            )
        self.target_frames = target_frames
        self.root, self.version = Path(root), version
        self.labels_root = Path(labels_root) if labels_root else self.root / "bevlab" / "pon_labels"
        self.size, self.depth_source, self.pv_source = tuple(size), depth_source, pv_source

    def prepare_data(self) -> None:
        self.nusc = NuScenesIndex(self.root, self.version)

    def has_split(self, split: str) -> bool:
        return split != "test"

    def make_split(self, split: str, targets: TargetConfig, train: bool) -> NuScenesSequences:
        if not hasattr(self, "nusc"):
            self.prepare_data()
        label_free = train and self.label_free
        rendering_inputs = (self.root / "bevlab" / "depth" / self.depth_source).is_dir()
        return NuScenesSequences(
            self.nusc,
            split,
            self.labels_root,
            size=self.size,
            targets=targets,
            load_bev=not label_free,
            with_targets=label_free or (not train and rendering_inputs),
            depth_source=self.depth_source,
            pv_source=self.pv_source,
            seed=self.seed,
            on_error=self.on_error,
            target_images=self.target_images,
            target_frames=self.target_frames,
        )
