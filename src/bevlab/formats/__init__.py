"""File formats at the bottom of bevlab's layers (importing nothing of bevlab but geometry):
label, depth and occupancy encodings, PNG and atomic writes (``encodings``), CARLA's
sensor encodings and frames (``carla``). World, data, report, checkpoints use them."""
