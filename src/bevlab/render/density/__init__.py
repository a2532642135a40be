"""Learned geometry for volumetric RendBEV: a Behind-the-Scenes-style density field
(``field``), its self-supervision by view synthesis (``photometric``), and the frozen
field as the volumetric renderer's density source (``source``)."""

from bevlab.render.density.field import DensityField
from bevlab.render.density.source import FieldDensity, load_field_weights

__all__ = ["DensityField", "FieldDensity", "load_field_weights"]
