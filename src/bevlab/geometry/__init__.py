"""Geometry core: every frame, axis and index convention of bevlab is fixed here.

Modules: ``camera`` (pinhole K, unprojection/projection), ``pose`` (SE(3)), ``bev``
(the BEV grid), ``rig`` (camera mounting and ``T_bev_cam``), ``homography`` (ground plane).
"""

from bevlab.geometry.bev import BEVGrid, points_to_bev
from bevlab.geometry.camera import (
    crop_intrinsics,
    in_image,
    intrinsics_from_hfov,
    invert_intrinsics,
    normalise_pixels,
    pixel_grid,
    pixel_rays,
    project,
    scale_intrinsics,
    unproject_depth,
    unproject_range,
)
from bevlab.geometry.homography import apply_homography, ground_homography
from bevlab.geometry.pose import (
    compose,
    from_euler,
    from_quaternion,
    invert,
    make_pose,
    perturb_pose,
    relative_pose,
    transform_points,
)
from bevlab.geometry.rig import CameraMount, CameraRig, t_bev_cam_from_mount

__all__ = [
    "BEVGrid",
    "CameraMount",
    "CameraRig",
    "apply_homography",
    "compose",
    "crop_intrinsics",
    "from_euler",
    "from_quaternion",
    "ground_homography",
    "in_image",
    "intrinsics_from_hfov",
    "invert",
    "invert_intrinsics",
    "make_pose",
    "normalise_pixels",
    "perturb_pose",
    "pixel_grid",
    "pixel_rays",
    "points_to_bev",
    "project",
    "relative_pose",
    "scale_intrinsics",
    "t_bev_cam_from_mount",
    "transform_points",
    "unproject_depth",
    "unproject_range",
]
