# Candidate quick SkyEye (issue 38): 4 height bins of the voxel grid instead of 8 (Fast-BEV's
# R18 configs lift into 4 height bins): half the voxels to sample and to refine.
# `model=skyeye +net=skyeye_z4`; other models do not read it.
z_bins: 4
