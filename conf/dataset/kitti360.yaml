# The real KITTI-360 with SkyEye's KITTI-360-BEV labels. The adapter is not built yet:
# bevlab stops with a message; run the same recipe with dataset=synthetic_kitti360.
defaults:
  - synthetic_kitti360
  - _self_
name: kitti360
kind: kitti360
root: ${paths.data_dir}/kitti360
