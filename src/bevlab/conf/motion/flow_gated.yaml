# Motion-aware RendBEV (beyond the thesis): `python src/train.py +motion=flow_gated`.
# The BEV flow of +motion=flow, times the predicted probability (detached) that a cell
# holds one of dynamic_classes: zero on static cells, so the rendering loss cannot move
# samples of the ground (classes not in the dataset are left out; at least one must match).
defaults:
  - flow
  - _self_
dynamic_classes: [car, truck, bus, trailer, pedestrian, motorcycle, bicycle, person, two_wheeler]
