# The real KITTI-360 in its native layout with SkyEye's KITTI-360-BEV labels
# (bevlab.data.kitti360): front camera (rectified cam0), SkyEye's 8 classes and its
# 704 x 768 grid of 25/336 m cells on the ground below the camera (x 0..52.4 m forward, y 28.6 m left
# .. 28.6 m right), SkyEye's train/val splits and label-fraction files.
defaults:
  - synthetic_kitti360
  - override datamodule: kitti360
  - _self_
name: kitti360
kind: kitti360
root: ${paths.data_dir}/kitti360
labels_root: null                # SkyEye's KITTI-360-BEV; null: <root>/KITTI-360-BEV
image_size: [1408, 384]          # (W, H) the thesis' input size (SkyEye's front_resize)
camera_height: 1.55              # m above the ground (SkyEye's extrinsics)
camera_pitch: 5.6416             # degrees cam0 looks down (SkyEye's fv_extrinsics): the BEV
                                 # frame and grid.z are level with the ground, not the camera
label_resolution: 0.07440476190476191  # m per mask pixel (25 m / 336 px)
unproj_coarse: 4                 # the thesis: a 1/4-resolution BEV, upsampled (nearest)
fraction_rule: skyeye            # labelled fraction: SkyEye's split/percentages/train_<p>.txt
depth_sources:                   # <root>/bevlab/depth/<source>/<seq>/<frame>.png|.npy per
  large: metric3d_giant2         # depth model of the ablation (dataset.world.depth_model)
  small: metric3d_small
depth_source: ${dataset.depth_sources.${dataset.world.depth_model}}
pv_source: s4c                   # <pv_root>, default <root>/bevlab/pv/<source>/
pv_root: null
pv_format: s4c                   # s4c: <seq>/image_00/data_192x640/<frame>.png, Cityscapes
                                 # train ids | generic: <seq>/<frame>.png + classes.json
pv_to_bev:                       # s4c: Cityscapes class -> BEV class (SkyEye's merge);
  road: road                     # unlisted classes (pole, traffic light / sign,
  sidewalk: sidewalk             # vegetation, sky, train) are ignored
  building: building
  wall: building
  fence: building
  terrain: terrain
  person: person
  rider: two_wheeler
  motorcycle: two_wheeler
  bicycle: two_wheeler
  car: car
  truck: truck
  bus: truck
voxel_resolution: 0.5952380952380952  # the SkyEye-style model's voxels: SkyEye's 8 x 8
                                 # label cells (88 x 96 voxels), upsampled to the grid
grid:                            # SkyEye: 704 forward x 768 lateral cells
  x: [0.0, 52.38095238095238]
  y: [28.571428571428573, -28.571428571428573]
  resolution: ${dataset.label_resolution}
  z: [-1.0, 3.0]
