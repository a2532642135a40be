"""The batch every datamodule yields (``collate``): a ``TypedDict``, so its keys, shapes
and frames are written once (docs/DESIGN.md, "Batch"). B samples, S target frames per
sample, C classes, H x W the reference image, H' x W' the target frames (the renderer's
stride), Hb x Wb the BEV grid. Which keys a batch has depends on the mode and the
dataset (``total=False``): rendering supervision adds the ``tgt_*`` keys, BEV
supervision and evaluation ``bev_target`` / ``bev_valid``."""

from __future__ import annotations

from typing import TypedDict

from torch import Tensor


class Batch(TypedDict, total=False):
    image: Tensor  # B x 3 x H x W float in [0, 1]: the reference frame
    K: Tensor  # B x 3 x 3: its intrinsics (pixels)
    T_bev_cam: Tensor  # B x 4 x 4: camera -> BEV frame (geometry/, "Conventions")
    tgt_depth: Tensor  # B x S x H' x W' z-depth (m) of the target frames, 0: none
    tgt_K: Tensor  # B x S x 3 x 3: the target frames' intrinsics at H' x W'
    T_ref_tgt: Tensor  # B x S x 4 x 4: target camera -> reference camera
    tgt_semantics: Tensor  # B x S x H' x W' ids, or B x S x C x H' x W' bools (multilabel)
    tgt_valid: Tensor  # B x S x H' x W' bool: pixels with a PV label
    tgt_is_ref: Tensor  # B x S bool: the target is the reference frame
    tgt_dt: Tensor  # B x S seconds from the reference time (motion)
    tgt_image: Tensor  # B x S x 3 x H' x W': density-field training, data.target_images
    tgt_speed: Tensor  # B x S x H' x W' m/s of the object each pixel sees (synthetic)
    occupancy: Tensor  # B x Z x Hb x Wb bool: the world's voxels (volumetric, world density)
    bev_target: Tensor  # B x Hb x Wb ids, or B x C x Hb x Wb bools (multilabel)
    bev_valid: Tensor  # B x Hb x Wb bool: cells that are scored / supervised
    meta: list[dict]  # per sample: seq_id, frame
    skipped: list[str]  # messages of the samples skipped under data.on_error=skip
