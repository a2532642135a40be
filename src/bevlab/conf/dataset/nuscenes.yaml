# The real nuScenes in its native layout (bevlab.data.nuscenes): CAM_FRONT, PON's 14
# classes and 0.25 m grid in the camera frame, PON's train/val scenes.
defaults:
  - synthetic_nuscenes
  - override datamodule: nuscenes
  - _self_
name: nuscenes
kind: nuscenes
root: ${paths.data_dir}/nuscenes
version: v1.0-trainval           # or v1.0-mini
labels_root: null                # PON labels; null: <root>/bevlab/pon_labels
image_size: [896, 448]           # (W, H) the thesis' input size; K is scaled with it
depth_sources:                   # <root>/bevlab/depth/<source>/ per depth model of the
  large: metric3d_giant2         # ablation (dataset.world.depth_model): the thesis' Giant
  small: metric3d_small          # model, and the Small one of its depth ablation
depth_source: ${dataset.depth_sources.${dataset.world.depth_model}}
pv_source: pseudo                # <root>/bevlab/pv/<source>/
unproj_coarse: 1                 # the thesis' depth unprojection: PON's 0.25 m cells
target_frames: keyframes         # what target offsets count: keyframes (2 Hz, the thesis'
                                 # rate: its depth covers the keyframes) | all (~12 Hz)
grid:                            # PON's labels: x forward 1..50 m, y 25 m left .. 25 m
  x: [0.875, 49.875]             # right, 0.25 m cells centred on PON's cell points (its
  y: [25.125, -24.875]           # labels rasterise camera x = -25 + 0.25 c, z = 1 + 0.25 r)
  resolution: 0.25
  z: [-4.0, 2.0]                 # relative to the camera (PON's y in [-2, 4])
