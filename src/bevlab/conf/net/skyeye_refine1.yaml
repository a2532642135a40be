# Candidate quick SkyEye (issue 38): one 3x3x3 refinement convolution of the voxel volume
# instead of two (the refinement is 41 % of SkyEye's forward FLOPs at the quick widths,
# docs/performance.md). `model=skyeye +net=skyeye_refine1`; other models do not read it.
conv3d_layers: 1
