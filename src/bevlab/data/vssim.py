"""VS-Sim (CARLA) in bevlab's VS-Sim layout (``VSSimSequences``) and its datamodule
(``VSSimDataModule``). No public layout of VS-Sim exists; this one
is ours (the synthetic world writes it: ``python -m bevlab.world.export_vssim``):

    <root>/viewpoints.json    {"<viewpoint>": {"x", "y", "z", "pitch", "yaw", "roll",
                              "width", "height", "fov"[, "K"]}}: each camera relative to
                              the ego vehicle as a CARLA Transform (metres, degrees; z is
                              the height above the ground), its image size and horizontal
                              field of view (K = [[f, 0, W/2], [0, f, H/2]], f = W / (2
                              tan(fov / 2)), CARLA's, unless "K" gives the 3x3 matrix)
    <root>/bev.json           {"x": [near, far], "y": [left, right], "resolution": m,
                              "classes": [names]}: the BEV masks' grid in the ego frame
                              (x forward, y left; row 0 the nearest row, column 0 the
                              leftmost) and the class of each id
    <root>/splits/{train,val,test}.txt   one "<town>/<trajectory>" per line (val optional:
                              the test split is used)
    <root>/<town>/<trajectory>/poses.json   [{"x", "y", "z", "pitch", "yaw", "roll"[,
                              "time"]}, ...]: the ego vehicle in the CARLA world, one per
                              frame, and its time in seconds (default: the frame index,
                              VS-Sim's 1 Hz)
    <root>/<town>/<trajectory>/<viewpoint>/rgb/{frame:06d}.png
                                           depth/{frame:06d}.png      CARLA depth (24-bit)
                                           semantic/{frame:06d}.png   CARLA tag in red
                                           bev/{frame:06d}.png        uint8 ids of bev.json's
                                                                      classes, 255 unknown

Frames (``bevlab.formats.carla``): CARLA's left-handed frames become bevlab's right-handed
ones; the BEV frame is the ego frame (its origin on the ground below the vehicle origin),
so ``T_bev_cam`` is the camera's mounting, offsets included, and
``T_world_cam = T_world_ego @ T_bev_cam``. Viewpoint folder names are bevlab's rig presets
without the ``vssim_`` prefix (default, bottom, top_left, roll_p5, pitch_m10, ...).
PV semantics: CARLA tags (``tags``: ``new`` since 0.9.14, ``old`` before) mapped to the
VS-Sim classes by ``TAG_TO_CLASS``; other tags are ignored. VS-Sim gives ground-truth PV
semantics and depth, so ``pv_source`` / ``depth_source`` are ``gt`` here.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import torch

from bevlab.data.datamodule import BEVDataModule
from bevlab.data.frames import ReferenceFrames, TargetConfig, target_frames
from bevlab.formats import carla
from bevlab.formats.encodings import read_png
from bevlab.geometry import BEVGrid
from bevlab.world.schemes import IGNORE

TAG_TO_CLASS = {
    "road": "road", "road_line": "road", "sidewalk": "sidewalk", "building": "building",
    "wall": "wall", "fence": "wall", "guard_rail": "wall", "vegetation": "vegetation",
    "terrain": "terrain", "pedestrian": "person", "rider": "two_wheeler",
    "motorcycle": "two_wheeler", "bicycle": "two_wheeler", "car": "car", "truck": "truck",
    "bus": "truck",
    "vehicles": "car",  # old tags: one class for every vehicle
}  # fmt: skip
LAYOUT_FILES = ("viewpoints.json", "bev.json", "splits/train.txt", "splits/test.txt")


def viewpoint_name(rig: str) -> str:
    """bevlab's rig preset -> the VS-Sim viewpoint folder (``vssim_top_left`` -> ``top_left``)."""
    return rig.removeprefix("vssim_")


def missing_files(root: Path, viewpoints: list[str]) -> list[str]:
    """Paths of the layout that are not there (the layout files, the viewpoint entries)."""
    root = Path(root)
    out = [str(root / f) for f in LAYOUT_FILES if not (root / f).is_file()]
    if not out:
        known = json.loads((root / "viewpoints.json").read_text())
        out += [
            f"{root / 'viewpoints.json'}: viewpoint '{v}'" for v in viewpoints if v not in known
        ]
    return out


def tag_lut(tags: str, class_names: list[str]) -> torch.Tensor:
    """(256,) long: CARLA tag -> BEV class id (255 for tags without a class)."""
    if tags not in carla.TAGS:
        raise ValueError(f"dataset.carla_tags: expected one of {list(carla.TAGS)}, got '{tags}'")
    lut = torch.full((256,), IGNORE, dtype=torch.long)
    for i, name in enumerate(carla.TAGS[tags]):
        c = TAG_TO_CLASS.get(name)
        if c is not None and c in class_names:
            lut[i] = class_names.index(c)
    return lut


def intrinsics(v: dict, where: str) -> torch.Tensor:
    if "K" in v:
        return torch.tensor(v["K"], dtype=torch.float32)
    try:
        f = v["width"] / (2 * math.tan(math.radians(v["fov"]) / 2))
    except KeyError as e:
        raise ValueError(f"{where}: expected 'width' and 'fov' (or 'K'), missing {e}") from None
    return torch.tensor([[f, 0, v["width"] / 2], [0, f, v["height"] / 2], [0, 0, 1]]).float()


@dataclass
class VSSimSequences(ReferenceFrames):
    """Samples of one split from one or several viewpoints (batch keys as
    ``SyntheticSequences``; ``meta`` also names the viewpoint)."""

    root: Path
    split: str
    viewpoints: list[str]
    class_names: list[str]
    grid: BEVGrid
    targets: TargetConfig = field(default_factory=TargetConfig)
    load_bev: bool = True
    with_targets: bool = True
    tags: str = "new"
    seed: int = 0
    on_error: str = "stop"
    target_images: bool = False  # tgt_image (S, 3, H, W) with the targets

    def __post_init__(self) -> None:
        self.root = Path(self.root)
        missing = missing_files(self.root, self.viewpoints)
        if missing:
            raise FileNotFoundError(
                f"VS-Sim not found at {self.root}: missing {missing[:4]}"
                f"{f' and {len(missing) - 4} more' if len(missing) > 4 else ''} (layout: "
                f"bevlab.data.vssim; the synthetic world writes it with python -m "
                f"bevlab.world.export_vssim); or run on the synthetic twin with "
                f"dataset=synthetic_vssim"
            )
        self.cams = json.loads((self.root / "viewpoints.json").read_text())
        self._lut = tag_lut(self.tags, self.class_names)
        self._bev_lut = self._bev_mapping()
        split_file = self.root / "splits" / f"{self.split}.txt"
        if not split_file.is_file():
            split_file = self.root / "splits" / "test.txt"  # no val split: the test split
        self.sequences = [s for s in split_file.read_text().split() if s]
        self.poses, self.times = {}, {}
        self.index = []
        for s in self.sequences:
            f = self.root / s / "poses.json"
            try:
                poses = json.loads(f.read_text())
                self.poses[s] = torch.stack([carla.transform(p) for p in poses])
                self.times[s] = torch.tensor(
                    [p.get("time", float(k)) for k, p in enumerate(poses)], dtype=torch.float64
                )
            except (OSError, ValueError, KeyError) as e:
                raise ValueError(f"{f}: expected a list of CARLA transforms ({e})") from None
            n = len(self.poses[s])
            self.index += [(f"{v}:{s}", k) for v in self.viewpoints for k in range(n)]

    def _bev_mapping(self) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """(256,) id map of bev.json's classes to ``class_names`` and the rows and columns
        of the masks' grid that hold the dataset grid's cells (``BEVGrid.cells_in``)."""
        path = self.root / "bev.json"
        b = json.loads(path.read_text())
        lut = torch.full((256,), IGNORE, dtype=torch.long)
        for i, c in enumerate(b["classes"]):
            if c in self.class_names:
                lut[i] = self.class_names.index(c)
        masks = BEVGrid(x=b["x"], y=b["y"], resolution=b["resolution"])
        self._bev_grid_shape = masks.shape
        try:
            return lut, self.grid.cells_in(masks)
        except ValueError as e:
            raise ValueError(
                f"{path}: the BEV masks' grid (x {b['x']}, y {b['y']}, {b['resolution']} m) "
                f"does not contain dataset.grid on whole cells ({e})"
            ) from None

    def _file(self, seq: str, view: str, kind: str, k: int) -> Path:
        return self.root / seq / view / kind / f"{k:06d}.png"

    def _rgb(self, seq: str, view: str, k: int) -> torch.Tensor:
        """Frame k's image (3, H, W) in [0, 1] (an alpha channel is dropped)."""
        rgb = read_png(self._file(seq, view, "rgb", k))[..., :3]
        return torch.from_numpy(rgb.copy()).permute(2, 0, 1).float() / 255.0

    def _load(self, i: int) -> dict:
        key, t = self.index[i]
        view, seq = key.split(":", 1)
        cam = self.cams[view]
        K = intrinsics(cam, f"{self.root / 'viewpoints.json'}: '{view}'")
        T_bev_cam = carla.camera_pose(cam).float()
        rgb = self._rgb(seq, view, t)
        H, W = rgb.shape[1:]
        if (W, H) != (cam["width"], cam["height"]):
            raise ValueError(
                f"{self._file(seq, view, 'rgb', t)}: image is {W}x{H} but viewpoints.json says "
                f"{cam['width']}x{cam['height']} for '{view}'"
            )
        out = {
            "image": rgb,
            "K": K,
            "T_bev_cam": T_bev_cam,
            "meta": {"seq_id": seq, "frame": t, "viewpoint": view},
        }
        if self.with_targets:
            T_world = (self.poses[seq].double() @ T_bev_cam.double()).float()
            n = len(T_world)
            tgt = [min(max(t + o, 0), n - 1) for o in self.targets.offsets]

            def depth_of(k: int) -> torch.Tensor:
                return carla.decode_depth(read_png(self._file(seq, view, "depth", k))[..., :3])

            def pv_of(k: int) -> tuple[torch.Tensor, torch.Tensor]:
                tag = torch.from_numpy(
                    read_png(self._file(seq, view, "semantic", k))[..., 0].copy()
                )
                ids = self._lut[tag.long()]
                return ids, ids != IGNORE

            g = torch.Generator().manual_seed(self.seed * 1_000_003 + i)
            times = self.times[seq]
            image_of = (lambda k: self._rgb(seq, view, k)) if self.target_images else None
            out.update(
                target_frames(self.targets, T_world, t, tgt, K, depth_of, pv_of, g, times, image_of)
            )
        if self.load_bev:
            path = self._file(seq, view, "bev", t)
            raw = torch.from_numpy(read_png(path).copy()).long()
            if tuple(raw.shape) != self._bev_grid_shape:
                raise ValueError(
                    f"{path}: BEV mask is {tuple(raw.shape)} but bev.json's grid is "
                    f"{self._bev_grid_shape} (rows, columns)"
                )
            lut, (rows, cols) = self._bev_lut
            ids = lut[raw[rows][:, cols]]
            out.update(bev_target=ids, bev_valid=ids != IGNORE)
        return out


class VSSimDataModule(BEVDataModule):
    """VS-Sim (CARLA) in bevlab's layout (``bevlab.data.vssim``), the viewpoint(s) of
    ``rigs`` (bevlab's rig presets, ``dataset.world.rig``: a name or a list), or of
    ``viewpoint`` alone; the val split is the layout's val, or its test split when there
    is none."""

    viewpoints = True

    def __init__(
        self,
        root: str,
        rigs: str | list[str],
        class_names: list[str],
        tags: str = "new",
        rig_sampler: dict | None = None,
        viewpoint: str | None = None,
        **kwargs,
    ):
        super().__init__(viewpoint=viewpoint, **kwargs)
        if viewpoint is None and rig_sampler:
            raise ValueError(
                "dataset.world.rig_sampler: random rigs exist only in the synthetic world; "
                "recorded VS-Sim has its 8 viewpoints (use dataset=synthetic_vssim)"
            )
        rigs = [viewpoint] if viewpoint is not None else rigs
        rigs = [rigs] if isinstance(rigs, str) else list(rigs)
        self.root, self.tags = Path(root), tags
        self.folders = [viewpoint_name(r) for r in rigs]
        self.class_names = list(class_names)

    def make_split(self, split: str, targets: TargetConfig, train: bool) -> VSSimSequences:
        label_free = train and self.label_free
        return VSSimSequences(
            self.root,
            split,
            self.folders,
            self.class_names,
            self.grid,
            targets,
            load_bev=not label_free,
            with_targets=label_free or not train,
            tags=self.tags,
            seed=self.seed,
            on_error=self.on_error,
            target_images=self.target_images,
        )
