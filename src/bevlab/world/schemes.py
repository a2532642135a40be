"""Label schemes: one world, labelled three ways (nuScenes-, KITTI-360-, VS-Sim-like).

A scheme fixes
    * the BEV classes and whether BEV labels are multilabel (bit sets) or multiclass (ids);
    * the PV label space (what an off-the-shelf PV segmenter outputs: ids, 255 = ignore);
    * ``pv_to_bev``: how a PV id becomes a BEV target of the renderer. Multilabel schemes
      give a multi-hot row per PV id; multiclass schemes give a BEV id (255 = ignore).

PV -> BEV mappings (documented choices):
    * nuscenes: PV ids are the 14 PON classes plus ``background`` (buildings,
      vegetation, sky, ...): ped_crossing and carpark also set drivable_area, background
      sets no class.
    * kitti360: PV ids are the 19 Cityscapes train ids. road->road, sidewalk->sidewalk,
      building/wall/fence->building, terrain->terrain, person/rider->person,
      motorcycle/bicycle->two-wheeler, car->car, truck/bus/train->truck; vegetation,
      pole, traffic light/sign and sky are ignored (their points are not at the height
      of the BEV class below them).
    * vssim: PV ids are the 10 non-occlusion VS-Sim classes (identity to BEV ids);
      BEV adds ``occlusion``: cells inside the field of view that the camera cannot see.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from bevlab.world.materials import MATERIALS, OBJECTS, M

IGNORE = 255

PON_CLASSES = ("drivable_area", "ped_crossing", "walkway", "carpark") + OBJECTS
CITYSCAPES_TRAIN_IDS = (
    "road",
    "sidewalk",
    "building",
    "wall",
    "fence",
    "pole",
    "traffic_light",
    "traffic_sign",
    "vegetation",
    "terrain",
    "sky",
    "person",
    "rider",
    "car",
    "truck",
    "bus",
    "train",
    "motorcycle",
    "bicycle",
)
SKYEYE_CLASSES = (
    "road",
    "sidewalk",
    "building",
    "terrain",
    "person",
    "two_wheeler",
    "car",
    "truck",
)
VSSIM_CLASSES = (
    "road",
    "sidewalk",
    "building",
    "wall",
    "vegetation",
    "terrain",
    "occlusion",
    "person",
    "two_wheeler",
    "car",
    "truck",
)


@dataclass(frozen=True)
class LabelScheme:
    """Class sets and mappings of one label scheme (see module docstring)."""

    name: str
    bev_classes: tuple[str, ...]
    multilabel: bool
    pv_classes: tuple[str, ...]
    material_to_pv: dict[str, str | None]
    material_to_bev: dict[str, tuple[str, ...]]
    pv_to_bev: dict[str, tuple[str, ...]]
    occlusion_class: str | None = None
    # PV classes that an emulated labeller confuses: (true, predicted, rate per segment)
    confusions: tuple[tuple[str, str, float], ...] = ()
    never_found: dict[str, str] | None = None  # PV class -> what the labeller outputs instead
    object_classes: tuple[str, ...] = ()
    crowns_occupy: bool = False  # tree crowns hide the ground in the BEV (a top-down camera's view)
    occlusion_rule: str = "camera"  # camera (strict visibility) | pon (PON's LiDAR-return rule)

    @property
    def num_classes(self) -> int:
        return len(self.bev_classes)

    def material_pv_lut(self) -> torch.Tensor:
        """(n_materials,) uint8: material id -> PV id (255 = ignore)."""
        lut = torch.full((len(MATERIALS),), IGNORE, dtype=torch.uint8)
        for mat, pv in self.material_to_pv.items():
            if pv is not None:
                lut[M[mat]] = self.pv_classes.index(pv)
        return lut

    def material_bev_lut(self) -> torch.Tensor:
        """(n_materials, C) bool: the BEV classes a material sets (multilabel) or, for
        multiclass schemes, a one-hot row (all False = ignore)."""
        lut = torch.zeros(len(MATERIALS), self.num_classes, dtype=torch.bool)
        for mat, classes in self.material_to_bev.items():
            for c in classes:
                lut[M[mat], self.bev_classes.index(c)] = True
        return lut

    def pv_to_bev_lut(self) -> torch.Tensor:
        """(n_pv + 1, C) float: PV id -> BEV target row; the last row is for ignore (255)."""
        lut = torch.zeros(len(self.pv_classes) + 1, self.num_classes)
        for pv, classes in self.pv_to_bev.items():
            for c in classes:
                lut[self.pv_classes.index(pv), self.bev_classes.index(c)] = 1.0
        return lut

    def pv_to_bev_ids(self) -> torch.Tensor:
        """(256,) long for multiclass schemes: PV id -> BEV id, 255 for ignored PV ids."""
        if self.multilabel:
            raise ValueError(f"scheme '{self.name}' is multilabel: use pv_to_bev_lut()")
        ids = torch.full((256,), IGNORE, dtype=torch.long)
        for pv, classes in self.pv_to_bev.items():
            if len(classes) > 1:
                raise ValueError(
                    f"scheme '{self.name}': PV class '{pv}' maps to several BEV classes"
                )
            if classes:
                ids[self.pv_classes.index(pv)] = self.bev_classes.index(classes[0])
        return ids

    def pv_valid_ids(self) -> torch.Tensor:
        """(256,) bool: PV ids that give a supervision target (not ignored)."""
        ok = torch.zeros(256, dtype=torch.bool)
        for pv in self.pv_to_bev:
            ok[self.pv_classes.index(pv)] = True
        return ok


_OBJ_NUSC = OBJECTS

NUSCENES = LabelScheme(
    name="nuscenes",
    bev_classes=PON_CLASSES,
    multilabel=True,
    pv_classes=PON_CLASSES + ("background",),
    material_to_pv={
        "sky": "background",
        "road": "drivable_area",
        "crossing": "ped_crossing",
        "sidewalk": "walkway",
        "carpark": "carpark",
        "terrain": "background",
        "vegetation": "background",
        "building": "background",
        "wall": "background",
        "fence": "background",
        **{o: o for o in _OBJ_NUSC},
    },
    material_to_bev={
        "road": ("drivable_area",),
        "crossing": ("drivable_area", "ped_crossing"),
        "sidewalk": ("walkway",),
        "carpark": ("drivable_area", "carpark"),
        **{o: (o,) for o in _OBJ_NUSC},
    },
    pv_to_bev={
        "drivable_area": ("drivable_area",),
        "ped_crossing": ("drivable_area", "ped_crossing"),
        "walkway": ("walkway",),
        "carpark": ("drivable_area", "carpark"),
        **{o: (o,) for o in _OBJ_NUSC},
        "background": (),
    },
    confusions=(
        ("truck", "bus", 0.15),
        ("bus", "truck", 0.15),
        ("trailer", "truck", 0.3),
        ("construction_vehicle", "truck", 0.3),
        ("motorcycle", "bicycle", 0.2),
        ("bicycle", "motorcycle", 0.2),
        ("walkway", "drivable_area", 0.05),
    ),
    never_found={"carpark": "drivable_area"},
    occlusion_rule="pon",
    object_classes=_OBJ_NUSC,
)

KITTI360 = LabelScheme(
    name="kitti360",
    bev_classes=SKYEYE_CLASSES,
    multilabel=False,
    pv_classes=CITYSCAPES_TRAIN_IDS,
    material_to_pv={
        "sky": "sky",
        "road": "road",
        "crossing": "road",
        "sidewalk": "sidewalk",
        "carpark": "road",
        "terrain": "terrain",
        "vegetation": "vegetation",
        "building": "building",
        "wall": "wall",
        "fence": "fence",
        "car": "car",
        "truck": "truck",
        "bus": "bus",
        "trailer": "truck",
        "construction_vehicle": "truck",
        "pedestrian": "person",
        "motorcycle": "motorcycle",
        "bicycle": "bicycle",
        "traffic_cone": "pole",
        "barrier": "fence",
    },
    material_to_bev={
        "road": ("road",),
        "crossing": ("road",),
        "carpark": ("road",),
        "sidewalk": ("sidewalk",),
        "terrain": ("terrain",),
        "vegetation": ("terrain",),
        "building": ("building",),
        "wall": ("building",),
        "fence": ("building",),
        "car": ("car",),
        "truck": ("truck",),
        "bus": ("truck",),
        "trailer": ("truck",),
        "construction_vehicle": ("truck",),
        "pedestrian": ("person",),
        "motorcycle": ("two_wheeler",),
        "bicycle": ("two_wheeler",),
    },
    pv_to_bev={
        "road": ("road",),
        "sidewalk": ("sidewalk",),
        "building": ("building",),
        "wall": ("building",),
        "fence": ("building",),
        "terrain": ("terrain",),
        "person": ("person",),
        "rider": ("person",),
        "car": ("car",),
        "truck": ("truck",),
        "bus": ("truck",),
        "train": ("truck",),
        "motorcycle": ("two_wheeler",),
        "bicycle": ("two_wheeler",),
    },
    confusions=(
        ("truck", "bus", 0.15),
        ("bus", "truck", 0.15),
        ("terrain", "vegetation", 0.1),
        ("sidewalk", "road", 0.05),
        ("motorcycle", "bicycle", 0.2),
        ("wall", "building", 0.2),
    ),
    object_classes=("person", "two_wheeler", "car", "truck"),
)

_VS_PV = tuple(c for c in VSSIM_CLASSES if c != "occlusion")
VSSIM = LabelScheme(
    name="vssim",
    bev_classes=VSSIM_CLASSES,
    multilabel=False,
    pv_classes=_VS_PV,
    material_to_pv={
        "sky": None,
        "road": "road",
        "crossing": "road",
        "carpark": "road",
        "sidewalk": "sidewalk",
        "terrain": "terrain",
        "vegetation": "vegetation",
        "building": "building",
        "wall": "wall",
        "fence": "wall",
        "car": "car",
        "truck": "truck",
        "bus": "truck",
        "trailer": "truck",
        "construction_vehicle": "truck",
        "pedestrian": "person",
        "motorcycle": "two_wheeler",
        "bicycle": "two_wheeler",
        "traffic_cone": None,
        "barrier": "wall",
    },
    material_to_bev={
        "road": ("road",),
        "crossing": ("road",),
        "carpark": ("road",),
        "sidewalk": ("sidewalk",),
        "terrain": ("terrain",),
        "vegetation": ("vegetation",),
        "building": ("building",),
        "wall": ("wall",),
        "fence": ("wall",),
        "barrier": ("wall",),
        "car": ("car",),
        "truck": ("truck",),
        "bus": ("truck",),
        "trailer": ("truck",),
        "construction_vehicle": ("truck",),
        "pedestrian": ("person",),
        "motorcycle": ("two_wheeler",),
        "bicycle": ("two_wheeler",),
    },
    pv_to_bev={c: (c,) for c in _VS_PV},
    occlusion_class="occlusion",
    crowns_occupy=True,
    confusions=(
        ("truck", "car", 0.1),
        ("terrain", "vegetation", 0.1),
        ("sidewalk", "road", 0.05),
        ("wall", "building", 0.2),
    ),
    object_classes=("person", "two_wheeler", "car", "truck"),
)

SCHEMES: dict[str, LabelScheme] = {s.name: s for s in (NUSCENES, KITTI360, VSSIM)}


def get_scheme(name: str) -> LabelScheme:
    """The scheme called ``name`` (nuscenes, kitti360, vssim)."""
    if name not in SCHEMES:
        raise ValueError(f"unknown label scheme '{name}': expected one of {sorted(SCHEMES)}")
    return SCHEMES[name]
