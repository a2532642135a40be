# Motion-aware RendBEV (beyond the thesis): `python src/train.py +motion=mask_moved
# +dataset.world.speed=true`. As +motion=mask, but a dynamic-class pixel of another frame
# is left out only where the object it sees moved more than moved_m metres between t and
# t' (its speed times |t' - t|): parked cars and standing pedestrians keep every frame.
# Needs the world's per-pixel speed (+dataset.world.speed=true; recipe motion_mask_moved).
defaults:
  - mask
  - _self_
moved_m: 0.25         # half a cell of the nuScenes-like world's BEV grid
