# Target frames, depth, pose and PV label source of RendBEV (Tables 3.8-3.12), label fraction.
# offsets and pose noise are config groups (ablation/offsets, ablation/pose_noise) so that
# a multirun or a sweep can name a table row: `-m ablation/offsets=t,t-1_t+1,t-1_t+6`.
targets:
  depth_source: pred                    # gt | pred (emulated monocular depth, 'large')
  depth_noise: 0.0
  pv_source: pseudo                     # gt | pseudo
label_fraction: 1.0
