targets:
  offsets: [-1, 0, 1, 2, 3, 4, 5, 6]   # t' in t-1 .. t+6 (thesis default)
  depth_source: pred                    # gt | pred (emulated monocular depth, 'large')
  depth_noise: 0.0
  pose_trans_sigma: 0.0
  pose_rot_sigma: 0.0
  pv_source: pseudo                     # gt | pseudo
label_fraction: 1.0
