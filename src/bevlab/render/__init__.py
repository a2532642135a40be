"""Rendering a BEV into perspective views: semantic sampling, depth-based and volumetric renderers."""

from bevlab.render.depth import DepthRenderer
from bevlab.render.sampling import sample_bev
from bevlab.render.volumetric import StepDensity, VolumetricRenderer, WorldOccupancy

__all__ = ["DepthRenderer", "StepDensity", "VolumetricRenderer", "WorldOccupancy", "sample_bev"]
