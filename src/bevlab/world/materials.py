"""World materials: the fine-grained classes every surface of the synthetic world carries.

Label schemes (``schemes.py``) map these to the classes of nuScenes-, KITTI-360- and
VS-Sim-like label sets; code refers to materials by name (``M["car"]``).
"""

from __future__ import annotations

MATERIALS: tuple[str, ...] = (
    "sky",
    "road",
    "crossing",
    "sidewalk",
    "carpark",
    "terrain",
    "vegetation",
    "building",
    "wall",
    "fence",
    "car",
    "truck",
    "bus",
    "trailer",
    "construction_vehicle",
    "pedestrian",
    "motorcycle",
    "bicycle",
    "traffic_cone",
    "barrier",
)
M = {name: i for i, name in enumerate(MATERIALS)}

GROUND = ("road", "crossing", "sidewalk", "carpark", "terrain")
STRUCTURES = ("building", "wall", "fence", "vegetation")
OBJECTS = MATERIALS[MATERIALS.index("car") :]  # the ten nuScenes detection classes

# Real-world sizes (length, width, height) in metres, mean and relative spread.
OBJECT_SIZES: dict[str, tuple[tuple[float, float, float], float]] = {
    "car": ((4.6, 1.85, 1.55), 0.08),
    "truck": ((8.5, 2.5, 3.3), 0.15),
    "bus": ((11.5, 2.6, 3.2), 0.08),
    "trailer": ((10.0, 2.5, 3.6), 0.1),
    "construction_vehicle": ((6.5, 2.7, 3.1), 0.15),
    "pedestrian": ((0.6, 0.65, 1.75), 0.08),
    "motorcycle": ((2.1, 0.8, 1.45), 0.06),
    "bicycle": ((1.8, 0.6, 1.7), 0.05),
    "traffic_cone": ((0.4, 0.4, 0.75), 0.1),
    "barrier": ((2.4, 0.5, 1.0), 0.1),
}
