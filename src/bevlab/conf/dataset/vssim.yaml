# VS-Sim (CARLA) in bevlab's VS-Sim layout (bevlab.data.vssim): the viewpoint(s) come from
# dataset.world.rig as for the synthetic twin (vssim_default -> folder default).
defaults:
  - synthetic_vssim
  - override datamodule: vssim
  - _self_
name: vssim
kind: vssim
root: ${paths.data_dir}/vssim
carla_tags: new                  # CARLA semantic tags: new (>= 0.9.14) | old (0.9.10-0.9.13)
