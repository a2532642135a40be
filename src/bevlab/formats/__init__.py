"""File formats at the bottom of bevlab's layers (importing nothing of bevlab but geometry):
atomic writes and the full-disk error (``files``, standard library only), label, depth and
occupancy encodings and PNG (``encodings``), CARLA's sensor encodings and frames
(``carla``). World, data, lit, jobs and report use them."""
