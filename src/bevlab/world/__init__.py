"""The embedded default dataset: a procedural synthetic driving world.

``town`` (layout, height field, solids, agents) -> ``raycast`` -> ``frame`` (camera view,
BEV ground truth) -> ``sequence`` (an ego drive) -> ``writer`` (on-disk format);
``schemes`` (nuScenes/KITTI-360/VS-Sim-like labels), ``errors`` (emulated segmenter and
depth model), ``rigs`` (camera presets), ``spec`` (what a dataset is), ``generate`` and
``preview`` (command lines).
"""
