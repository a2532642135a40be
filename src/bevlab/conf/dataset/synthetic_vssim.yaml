# The VS-Sim-like synthetic world: multiclass, 11 classes with occlusion, 120 deg camera.
defaults:
  - datamodule: synthetic   # conf/dataset/datamodule/: the dataset's LightningDataModule
  - _self_
name: synthetic_vssim
kind: synthetic
root: null
multilabel: false
class_names: [road, sidewalk, building, wall, vegetation, terrain, occlusion, person,
              two_wheeler, car, truck]
object_classes: [person, two_wheeler, car, truck]
# the width (m) of each object class (nuScenes' mean box sizes; CARLA's classes):
# how far the footprint reaches behind a visible face (renderer=depth_objects)
object_extent_m: {person: 0.65, two_wheeler: 0.7, car: 1.85, truck: 2.5}
grid:
  x: [1.0, 33.0]
  y: [16.0, -16.0]
  resolution: 0.5
  z: [-1.0, 3.0]
world:
  scheme: vssim
  rig: vssim_default            # the viewpoint: any of the 8 vssim_* presets
  width: 192
  height: 108
  grid_x: ${dataset.grid.x}
  grid_y: ${dataset.grid.y}
  resolution: ${dataset.grid.resolution}
  grid_z: ${dataset.grid.z}
  fps: 1.0                      # VS-Sim samples at 1 Hz
  frames: 12
  seed: 0
  depth_model: large
  splits:
    train: {towns: 24, sequences_per_town: 4}
    val: {towns: 4, sequences_per_town: 3}
    test: {towns: 4, sequences_per_town: 3}
