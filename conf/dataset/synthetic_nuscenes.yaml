# The nuScenes-like synthetic world: multilabel, the 14 PON classes, front camera.
name: synthetic_nuscenes
kind: synthetic
root: null                     # null: generated on first use into the cache keyed by the spec hash
multilabel: true
class_names: [drivable_area, ped_crossing, walkway, carpark, car, truck, bus, trailer,
              construction_vehicle, pedestrian, motorcycle, bicycle, traffic_cone, barrier]
object_classes: [car, truck, bus, trailer, construction_vehicle, pedestrian, motorcycle,
                 bicycle, traffic_cone, barrier]
grid:                           # the BEV grid: defined here once, interpolated elsewhere
  x: [1.0, 33.0]
  y: [16.0, -16.0]
  resolution: 0.5
  z: [-1.0, 3.0]
world:
  scheme: nuscenes
  rig: nuscenes_front
  width: 192
  height: 108
  grid_x: ${dataset.grid.x}
  grid_y: ${dataset.grid.y}
  resolution: ${dataset.grid.resolution}
  grid_z: ${dataset.grid.z}
  fps: 2.0                      # nuScenes keyframes
  frames: 12
  seed: 0
  depth_model: large
  splits:
    train: {towns: 24, sequences_per_town: 4}
    val: {towns: 4, sequences_per_town: 3}
    test: {towns: 4, sequences_per_town: 3}
