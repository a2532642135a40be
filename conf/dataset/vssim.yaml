# VS-Sim (CARLA) in bevlab's documented layout. The adapter is not built yet:
# bevlab stops with a message; run the same recipe with dataset=synthetic_vssim.
defaults:
  - synthetic_vssim
  - _self_
name: vssim
kind: vssim
root: ${paths.data_dir}/vssim
