# The real nuScenes (v1.0-trainval) in its native layout. The adapter is not built yet:
# bevlab stops with a message; run the same recipe on the world with dataset=synthetic_nuscenes.
defaults:
  - synthetic_nuscenes
  - _self_
name: nuscenes
kind: nuscenes
root: ${paths.data_dir}/nuscenes
