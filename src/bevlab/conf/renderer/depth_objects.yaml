# Object-aware depth rendering (beyond the thesis, bevlab.render.segments): a target pixel
# whose PV target is an object class is rendered over the segment of its class's
# dataset.object_extent_m behind its surface point (samples points, their mean or max).
defaults:
  - depth
  - _self_
segments:
  _target_: bevlab.render.segments.ObjectSegments
  _convert_: all
  extent_m: ${dataset.object_extent_m}
  class_names: ${dataset.class_names}
  samples: 4
  reduce: max                 # the audit: objects 40.8 % (mean: 33.8 %), docs/recipes.md
