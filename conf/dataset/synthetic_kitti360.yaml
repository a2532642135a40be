# The KITTI-360-like synthetic world: multiclass, SkyEye's 8 BEV classes, Cityscapes PV ids.
name: synthetic_kitti360
kind: synthetic
root: null
multilabel: false
class_names: [road, sidewalk, building, terrain, person, two_wheeler, car, truck]
object_classes: [person, two_wheeler, car, truck]
grid:
  x: [1.0, 33.0]
  y: [16.0, -16.0]
  resolution: 0.5
  z: [-1.0, 3.0]
world:
  scheme: kitti360
  rig: kitti360_front
  width: 256
  height: 68
  grid_x: ${dataset.grid.x}
  grid_y: ${dataset.grid.y}
  resolution: ${dataset.grid.resolution}
  grid_z: ${dataset.grid.z}
  fps: 5.0                      # KITTI-360 records at 10 Hz; every second frame
  frames: 12
  seed: 0
  depth_model: large
  splits:
    train: {towns: 24, sequences_per_town: 4}
    val: {towns: 4, sequences_per_town: 3}
    test: {towns: 4, sequences_per_town: 3}
