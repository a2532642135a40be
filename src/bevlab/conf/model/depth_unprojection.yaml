# Depth unprojection of the PV pseudolabels with the predicted depth (no learning).
baseline: depth_unprojection
