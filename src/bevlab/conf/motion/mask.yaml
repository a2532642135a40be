# Motion-aware RendBEV (beyond the thesis): `python src/train.py +motion=mask`.
# Classes that move are supervised on the reference frame only (t' = t), static classes on
# every target frame; classes not in the dataset are left out (at least one must match).
strategy: mask
dynamic_classes: [car, truck, bus, trailer, pedestrian, motorcycle, bicycle, person, two_wheeler]
