"""Camera rig presets and random rig sampling.

VS-Sim (thesis Table 4.1): one frontal camera, 120 degrees HFOV, 16:9, at three windshield
positions (top-centre A, bottom-centre C, top-left B) and five rotations. Heights and
offsets are those of a mid-size car's windshield (our estimate: the thesis gives none).
nuScenes CAM_FRONT: fx = 1266 px at 1600 px width (HFOV 64.6 deg), about 1.51 m high.
KITTI-360 image_00: fx = 552.55 px at 1408 px width (HFOV 103.8 deg), about 1.55 m high.
Image sizes here are the aspect ratios; datasets choose the resolution.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from bevlab.geometry import CameraMount, CameraRig

_VS = dict(width=192, height=108, hfov=120.0)
_TOP, _BOTTOM, _LEFT = 1.55, 1.15, 0.45

RIGS: dict[str, CameraRig] = {
    "vssim_default": CameraRig("vssim_default", **_VS, mount=CameraMount(height=_TOP)),
    "vssim_bottom": CameraRig("vssim_bottom", **_VS, mount=CameraMount(height=_BOTTOM)),
    "vssim_top_left": CameraRig("vssim_top_left", **_VS, mount=CameraMount(height=_TOP, y=_LEFT)),
    "vssim_roll_p5": CameraRig("vssim_roll_p5", **_VS, mount=CameraMount(height=_TOP, roll=5.0)),
    "vssim_pitch_m10": CameraRig(
        "vssim_pitch_m10", **_VS, mount=CameraMount(height=_TOP, pitch=-10.0)
    ),
    "vssim_pitch_m5": CameraRig(
        "vssim_pitch_m5", **_VS, mount=CameraMount(height=_TOP, pitch=-5.0)
    ),
    "vssim_pitch_p5": CameraRig("vssim_pitch_p5", **_VS, mount=CameraMount(height=_TOP, pitch=5.0)),
    "vssim_pitch_p10": CameraRig(
        "vssim_pitch_p10", **_VS, mount=CameraMount(height=_TOP, pitch=10.0)
    ),
    "nuscenes_front": CameraRig(
        "nuscenes_front", width=192, height=108, hfov=64.6, mount=CameraMount(height=1.51)
    ),
    "kitti360_front": CameraRig(
        "kitti360_front", width=256, height=68, hfov=103.8, mount=CameraMount(height=1.55)
    ),
    # held out from every training setting of the viewpoint study (Default, the mix, and
    # RigSampler's default ranges except pitch +7, which lies inside its pitch range)
    "heldout_yaw_p10": CameraRig(
        "heldout_yaw_p10", **_VS, mount=CameraMount(height=_TOP, yaw=10.0)
    ),
    "heldout_yaw_m10": CameraRig(
        "heldout_yaw_m10", **_VS, mount=CameraMount(height=_TOP, yaw=-10.0)
    ),
    "heldout_height_p08": CameraRig(
        "heldout_height_p08", **_VS, mount=CameraMount(height=_TOP + 0.8)
    ),
    "heldout_pitch_p7": CameraRig(
        "heldout_pitch_p7", **_VS, mount=CameraMount(height=_TOP, pitch=7.0)
    ),
}
VSSIM_VIEWPOINTS = tuple(k for k in RIGS if k.startswith("vssim_"))


def get_rig(name: str, width: int | None = None, height: int | None = None) -> CameraRig:
    """A preset rig, optionally rendered at another resolution (same HFOV)."""
    if name not in RIGS:
        raise ValueError(f"unknown rig '{name}': expected one of {sorted(RIGS)}")
    rig = RIGS[name]
    return rig.with_size(width or rig.width, height or rig.height)


@dataclass(frozen=True)
class RigSampler:
    """Uniform ranges (metres, degrees) for training-time viewpoint augmentation."""

    base: str = "vssim_default"
    height: tuple[float, float] = (1.1, 1.9)
    lateral: tuple[float, float] = (-0.5, 0.5)
    roll: tuple[float, float] = (-5.0, 5.0)
    pitch: tuple[float, float] = (-10.0, 10.0)
    yaw: tuple[float, float] = (-5.0, 5.0)

    def sample(
        self, g: torch.Generator, width: int | None = None, height: int | None = None
    ) -> CameraRig:
        def u(r):
            return r[0] + (r[1] - r[0]) * torch.rand((), generator=g).item()

        base = get_rig(self.base, width, height)
        m = CameraMount(
            height=u(self.height),
            y=u(self.lateral),
            roll=u(self.roll),
            pitch=u(self.pitch),
            yaw=u(self.yaw),
        )
        return CameraRig(f"{self.base}_random", base.width, base.height, base.hfov, m)
