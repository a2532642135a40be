"""KITTI-360 read in its native layout, with SkyEye's KITTI-360-BEV labels, S4C's PV
pseudolabels and precomputed depth for RendBEV (``Kitti360Sequences``; its files:
``bevlab.data.kitti360_index``), and its datamodule (``Kitti360DataModule``).

Layout (docs/formats.md, "KITTI-360"), ``<seq>`` = ``2013_05_28_drive_{nnnn}_sync``:

    <root>/calibration/perspective.txt            P_rect_00 (K of the rectified cam0), S_rect_00
    <root>/data_2d_raw/<seq>/image_00/data_rect/{frame:010d}.png     1408 x 376
    <root>/data_poses/<seq>/cam0_to_world.txt     frame + 16 floats: rectified cam0 -> world
    <labels_root>/metadata_ortho.bin              msgpack {"meta", "images": [{"id", "cat", ...}]}
    <labels_root>/bev_msk/bev_ortho/<id>.png      per-image segment ids; class = cat[segment]
    <labels_root>/split/{train,val}.txt           ids "<seq>;{frame:010d}"
    <labels_root>/split/percentages/train_{p}.txt the labelled fractions (p = 0.1, 1, 10, 50, 100)
    <pv_root>/<seq>/image_00/data_192x640/{frame:010d}.png   S4C: Cityscapes train ids
    <root>/data_2d_semantics/train/<seq>/image_00/semantic/{frame:010d}.png   KITTI-360's
                                                  PV ground truth (label ids), for
                                                  ``ablation.targets.pv_source=gt``
    <root>/bevlab/depth/<source>/<seq>/{frame:010d}.png|.npy  z-depth, stated by meta.json

Frames and conventions: the BEV frame is the level ground below the camera (x forward,
y left, z up, origin on the ground under the camera): the camera frame (x right, y down,
z forward) pitched up by ``camera_pitch`` (degrees the camera looks down; SkyEye's
``fv_extrinsics``: 5.6416) with its axes renamed and shifted by ``camera_height`` (SkyEye:
1.55 m), so that the voxel band ``grid.z`` follows the ground at every range (in the
camera's own frame a 4 m band at 1.55 m lies under the ground beyond about 30 m). SkyEye's
own voxel grid is camera-aligned and 20 m tall (y in [-17, 3] m), which hides the tilt;
its BEV-to-image warper puts the BEV plane at the 5.6416 degrees to the camera used here. A mask is
stored sideways: rows run laterally (row 0 the leftmost, the rows centred on the camera),
columns forward (column 0 at the camera); each cell is ``label_resolution`` m (SkyEye's
orthographic label camera: 25 m / 336 px). Reading transposes it to bevlab's grid (row 0
nearest, column 0 leftmost) and takes the cells of ``dataset.grid`` (a window of whole
cells, at the same or a whole-multiple resolution: ``BEVGrid.cells_in``). Class ids are
SkyEye's 8 train ids (road, sidewalk, building, terrain, person, two-wheeler, car,
truck); 255 and anything else is ignored. A sequence is one drive's frames that have a
pose, in frame order (frames without a pose, where the car stood still, are left out and
counted); target offsets count those frames; times are frame / 10 s (10 Hz).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from PIL import Image

from bevlab.data.datamodule import BEVDataModule
from bevlab.data.depth_store import DepthStore
from bevlab.data.frames import ReferenceFrames, TargetConfig, target_frames
from bevlab.data.kitti360_index import Kitti360Index, frame_id, image_path, labelled_ids
from bevlab.data.pv_labels import IGNORE, multiclass_lut, read_class_map
from bevlab.data.required import missing_files, require_all
from bevlab.formats.encodings import read_png, read_rgb
from bevlab.geometry import BEVGrid, CameraMount, scale_intrinsics
from bevlab.world.schemes import CITYSCAPES_TRAIN_IDS, SKYEYE_CLASSES

log = logging.getLogger(__name__)

# KITTI-360's label ids (kitti360Scripts' labels.py, 'id' column), names as Cityscapes'
KITTI360_LABEL_IDS = (
    "unlabeled", "ego_vehicle", "rectification_border", "out_of_roi", "static", "dynamic",
    "ground", "road", "sidewalk", "parking", "rail_track", "building", "wall", "fence",
    "guard_rail", "bridge", "tunnel", "pole", "polegroup", "traffic_light", "traffic_sign",
    "vegetation", "terrain", "sky", "person", "rider", "car", "truck", "bus", "caravan",
    "trailer", "train", "motorcycle", "bicycle", "garage", "gate", "stop", "smallpole", "lamp",
    "trash_bin", "vending_machine", "box", "unknown_construction", "unknown_vehicle",
    "unknown_object",
)  # fmt: skip
SKYEYE_EXTRA_TO_BEV = {"garage": "building", "gate": "building"}  # beyond Cityscapes' names
FPS = 10.0
SKYEYE_RESOLUTION = 25.0 / 336.0  # m per mask pixel (SkyEye's bev_params: cam_z 25, f 336)
SKYEYE_PITCH = 5.6416  # degrees cam0 looks down from the ground plane (SkyEye's fv_extrinsics)
PV_FORMATS = ("s4c", "generic")


@dataclass
class Kitti360Sequences(ReferenceFrames):
    """Samples of one SkyEye split (batch keys as ``SyntheticSequences``; multiclass BEV
    ids of ``class_names``). ``size`` is the (W, H) images are resized to, with K scaled;
    depth and PV labels are resized (nearest) to it too."""

    kitti: Kitti360Index
    split: str
    grid: BEVGrid
    class_names: list[str] = field(default_factory=lambda: list(SKYEYE_CLASSES))
    size: tuple[int, int] = (1408, 384)
    targets: TargetConfig = field(default_factory=TargetConfig)
    load_bev: bool = True
    with_targets: bool = True
    camera_height: float = 1.55
    camera_pitch: float = SKYEYE_PITCH
    label_resolution: float = SKYEYE_RESOLUTION
    depth_source: str = "metric3d_giant2"
    pv_root: Path | None = None  # default <root>/bevlab/pv/<pv_source>
    pv_source: str = "s4c"
    pv_format: str = "s4c"
    pv_to_bev: dict | None = None  # s4c: Cityscapes class -> BEV class (or null)
    seed: int = 0
    on_error: str = "stop"
    target_images: bool = False

    def __post_init__(self) -> None:
        root = self.kitti.root
        self.frames: dict[str, list[int]] = {}  # seq -> frames with a pose, in order
        self.index: list[tuple[str, int]] = []
        position: dict[str, dict[int, int]] = {}  # seq -> frame -> its place in frames
        skipped = 0
        for sid in self.kitti.split(self.split):
            seq, frame = sid.split(";")
            if seq not in self.frames:
                self.frames[seq] = sorted(self.kitti.poses(seq))
                position[seq] = {f: k for k, f in enumerate(self.frames[seq])}
            if int(frame) in position[seq]:
                self.index.append((seq, position[seq][int(frame)]))
            else:
                skipped += 1
        if skipped:
            log.warning(
                "KITTI-360 %s: %d of %d samples have no pose in "
                "data_poses/<seq>/cam0_to_world.txt and are left out",
                self.split,
                skipped,
                skipped + len(self.index),
            )
        if not self.index:
            raise FileNotFoundError(
                f"KITTI-360 at {root}: no sample of split '{self.split}' has a pose"
            )
        self._id_lut = self._skyeye_lut()
        # pitch > 0 is nose up in CameraMount; camera_pitch counts degrees down
        self._bev_T = CameraMount(height=self.camera_height, pitch=-self.camera_pitch).T_bev_cam()
        problems = [missing_files(
            f"images in {root / 'data_2d_raw'}", self.image_files(),
            "download KITTI-360's data_2d_raw (image_00, data_rect) into dataset.root",
        )]  # fmt: skip
        if self.load_bev:
            problems.append(missing_files(
                f"SkyEye's BEV labels in {self.kitti.labels_root / 'bev_msk' / 'bev_ortho'}",
                [self._mask_path(self.sample_id(r)) for r in self.index],
                "download KITTI-360-BEV (SkyEye) into dataset.labels_root",
            ))  # fmt: skip
        if self.with_targets:
            targets = sorted(self._target_frames())
            depth_dir = root / "bevlab" / "depth" / self.depth_source
            how = (
                f"python -m bevlab.data.prepare depth --dataset kitti360 --root {root} --hub "
                f"<Metric3D clone> --checkpoint <.pth> --name {self.depth_source}"
            )
            if not depth_dir.is_dir():
                problems.append(
                    f"{depth_dir}: no precomputed depth for RendBEV (one file per frame, "
                    f"<seq>/<frame>); {how}"
                )
            else:
                self.depth = DepthStore(depth_dir)
                problems.append(missing_files(
                    f"depth in {depth_dir}",
                    [self.depth.path(f"{s}/{f:010d}") for s, f in targets], how,
                ))  # fmt: skip
            self.pv_dir = Path(self.pv_root or root / "bevlab" / "pv" / self.pv_source)
            try:
                self._pv_lut = self._pv_mapping()
            except FileNotFoundError as e:
                problems.append(str(e))
            else:
                gt = self.targets.pv_source == "gt"
                problems.append(missing_files(
                    "PV labels" + (" (KITTI-360's ground truth)" if gt else f" in {self.pv_dir}"),
                    [self._pv_path(s, f) for s, f in targets],
                    "KITTI-360's data_2d_semantics holds the training drives only"
                    if gt
                    else f"python -m bevlab.data.prepare pv --dataset kitti360 --root {root} "
                    f"--from <label PNGs> --classes <map.json> --name <name> (or dataset.pv_root)",
                ))  # fmt: skip
        require_all(problems)

    def image_files(self) -> list[Path]:
        """The images the samples read: reference frames, and targets with target_images."""
        paths = {image_path(self.kitti.root, *self._ref_frame(r)) for r in self.index}
        if self.with_targets and self.target_images:
            paths |= {image_path(self.kitti.root, s, f) for s, f in self._target_frames()}
        return sorted(paths)

    def _ref_frame(self, ref: tuple[str, int]) -> tuple[str, int]:
        """(seq, KITTI-360 frame number) of an index entry (seq, position in frames)."""
        seq, k = ref
        return seq, self.frames[seq][k]

    def _target_frames(self) -> set[tuple[str, int]]:
        """(seq, frame) of every frame a sample renders into (clipped at the drive's ends)."""
        out = set()
        for seq, k in self.index:
            frames = self.frames[seq]
            out |= {
                (seq, frames[min(max(k + o, 0), len(frames) - 1)]) for o in self.targets.offsets
            }
        return out

    def _skyeye_lut(self) -> torch.Tensor:
        """(256,) long: SkyEye's BEV train id -> index into ``class_names`` (255 ignore)."""
        lut = torch.full((256,), IGNORE, dtype=torch.long)
        for i, name in enumerate(SKYEYE_CLASSES):
            if name in self.class_names:
                lut[i] = self.class_names.index(name)
        return lut

    def _pv_mapping(self) -> torch.Tensor:
        if self.pv_format not in PV_FORMATS:
            raise ValueError(
                f"dataset.pv_format: expected one of {PV_FORMATS}, got '{self.pv_format}'"
            )
        if not self.pv_dir.is_dir() and self.targets.pv_source != "gt":
            raise FileNotFoundError(
                f"{self.pv_dir}: no PV labels for RendBEV; expected "
                + (
                    "S4C's pseudolabels (<seq>/image_00/data_192x640/<frame>.png, Cityscapes "
                    "train ids; set dataset.pv_root to where they are)"
                    if self.pv_format == "s4c"
                    else "<seq>/<frame>.png (uint8 ids) and classes.json"
                )
            )
        if self.targets.pv_source == "gt":
            to_bev = {**(self.pv_to_bev or {}), **SKYEYE_EXTRA_TO_BEV}
            return multiclass_lut(KITTI360_LABEL_IDS, to_bev, self.class_names, "dataset.pv_to_bev")
        if self.pv_format == "s4c":
            return multiclass_lut(
                CITYSCAPES_TRAIN_IDS, self.pv_to_bev or {}, self.class_names, "dataset.pv_to_bev"
            )
        classes, to_bev = read_class_map(self.pv_dir / "classes.json")
        return multiclass_lut(classes, to_bev, self.class_names, str(self.pv_dir / "classes.json"))

    def sample_id(self, ref: tuple[str, int]) -> str:
        return frame_id(*self._ref_frame(ref))

    def _image(self, seq: str, frame: int) -> torch.Tensor:
        rgb = read_rgb(image_path(self.kitti.root, seq, frame), self.size)
        return torch.from_numpy(rgb).permute(2, 0, 1).float() / 255.0

    def _pv_path(self, seq: str, frame: int) -> Path:
        if self.targets.pv_source == "gt":
            folder = self.kitti.root / "data_2d_semantics" / "train" / seq / "image_00" / "semantic"
        else:
            folder = (
                self.pv_dir / seq / ("image_00/data_192x640" if self.pv_format == "s4c" else "")
            )
        return folder / f"{frame:010d}.png"

    def _mask_path(self, sid: str) -> Path:
        return self.kitti.labels_root / "bev_msk" / "bev_ortho" / f"{sid}.png"

    def _pv(self, seq: str, frame: int) -> tuple[torch.Tensor, torch.Tensor]:
        path = self._pv_path(seq, frame)
        raw = read_png(path)
        if raw.ndim != 2 or raw.dtype != np.uint8:
            raise ValueError(
                f"{path}: expected a single-channel uint8 id map, got {raw.dtype} {raw.shape}"
            )
        ids = np.array(Image.fromarray(raw).resize(self.size, Image.NEAREST))
        bev = self._pv_lut[torch.from_numpy(ids).long()]
        return bev, bev != IGNORE

    def bev_labels(self, sid: str) -> torch.Tensor:
        """BEV class ids (Hb, Wb) on ``grid`` (255 ignore) of SkyEye's mask for ``sid``."""
        path = self._mask_path(sid)
        if sid not in self.kitti.cat:
            raise ValueError(
                f"{self.kitti.labels_root / 'metadata_ortho.bin'}: no entry for '{sid}'"
            )
        seg = torch.from_numpy(read_png(path).astype(np.int64))
        if seg.ndim != 2:
            raise ValueError(
                f"{path}: expected a single-channel segment id map, got {tuple(seg.shape)}"
            )
        cat = torch.tensor(self.kitti.cat[sid] or [IGNORE], dtype=torch.long)
        cat = torch.where((cat >= 0) & (cat < len(SKYEYE_CLASSES)), cat, IGNORE)
        ids = torch.where(seg < len(cat), cat[seg.clamp(max=len(cat) - 1)], IGNORE)
        ids = torch.where(ids == IGNORE, IGNORE, self._id_lut[ids.clamp(max=255)])
        rows, cols = seg.shape  # lateral, forward
        r = self.label_resolution
        masks = BEVGrid(x=(0.0, cols * r), y=(rows * r / 2, -rows * r / 2), resolution=r)
        try:
            i, j = self.grid.cells_in(masks)
        except ValueError as e:
            raise ValueError(f"{path}: dataset.grid does not fit the mask ({e})") from None
        return ids.T[i][:, j]

    def _load(self, i: int) -> dict:
        seq, k = self.index[i]
        frames = self.frames[seq]
        f = frames[k]
        W, H = self.size
        K = scale_intrinsics(self.kitti.K, W / self.kitti.size[0], H / self.kitti.size[1])
        out = {
            "image": self._image(seq, f),
            "K": K,
            "T_bev_cam": self._bev_T.clone(),
            "meta": {"seq_id": seq, "frame": f, "id": frame_id(seq, f)},
        }
        if self.with_targets:
            poses = self.kitti.poses(seq)
            T_world = torch.stack([poses[g] for g in frames])  # float64: world coordinates are km
            T_world = (torch.linalg.inv(T_world[k]) @ T_world).float()  # relative to frame k
            tgt = [min(max(k + o, 0), len(frames) - 1) for o in self.targets.offsets]

            def depth_of(n: int) -> torch.Tensor:
                return self.depth.read(f"{seq}/{frames[n]:010d}", self.size)

            def pv_of(n: int) -> tuple[torch.Tensor, torch.Tensor]:
                return self._pv(seq, frames[n])

            g = torch.Generator().manual_seed(self.seed * 1_000_003 + i)
            times = torch.tensor(frames, dtype=torch.float64) / FPS
            image_of = (lambda n: self._image(seq, frames[n])) if self.target_images else None
            out.update(
                target_frames(self.targets, T_world, k, tgt, K, depth_of, pv_of, g, times, image_of)
            )
        if self.load_bev:
            ids = self.bev_labels(frame_id(seq, f))
            out.update(bev_target=ids, bev_valid=ids != IGNORE)
        return out


class Kitti360DataModule(BEVDataModule):
    """KITTI-360 with SkyEye's KITTI-360-BEV labels (``bevlab.data.kitti360``): SkyEye's
    train/val splits; the labelled fraction is SkyEye's percentage file (``fraction_rule:
    skyeye``) or bevlab's rules over the train split; the test split is val."""

    def __init__(
        self,
        root: str,
        labels_root: str | None,
        class_names: list[str],
        size: tuple[int, int] = (1408, 384),
        camera_height: float = 1.55,
        camera_pitch: float = SKYEYE_PITCH,
        label_resolution: float = 25.0 / 336.0,
        depth_source: str = "metric3d_giant2",
        pv_root: str | None = None,
        pv_source: str = "s4c",
        pv_format: str = "s4c",
        pv_to_bev: dict | None = None,
        **kwargs,
    ):
        super().__init__(**kwargs)
        self.root = Path(root)
        self.labels_root = Path(labels_root) if labels_root else self.root / "KITTI-360-BEV"
        self.reader = dict(
            grid=self.grid,
            class_names=list(class_names),
            size=tuple(size),
            camera_height=camera_height,
            camera_pitch=camera_pitch,
            label_resolution=label_resolution,
            depth_source=depth_source,
            pv_root=Path(pv_root) if pv_root else None,
            pv_source=pv_source,
            pv_format=pv_format,
            pv_to_bev=dict(pv_to_bev or {}),
        )

    def prepare_data(self) -> None:
        self.kitti = Kitti360Index(self.root, self.labels_root)

    def has_split(self, split: str) -> bool:
        return split != "test"

    def labelled(self, train_set: Kitti360Sequences) -> list[tuple[str, int]]:
        if self.fraction_rule != "skyeye":
            return super().labelled(train_set)
        wanted = labelled_ids(self.labels_root, self.fraction)
        return [r for r in train_set.index if train_set.sample_id(r) in wanted]

    def make_split(self, split: str, targets: TargetConfig, train: bool) -> Kitti360Sequences:
        if not hasattr(self, "kitti"):
            self.prepare_data()
        label_free = train and self.label_free
        depth = self.root / "bevlab" / "depth" / self.reader["depth_source"]
        return Kitti360Sequences(
            self.kitti,
            split,
            targets=targets,
            load_bev=not label_free,
            with_targets=label_free or (not train and depth.is_dir()),
            seed=self.seed,
            on_error=self.on_error,
            target_images=self.target_images,
            **self.reader,
        )
