# Inverse perspective mapping of the PV pseudolabels (no learning, no checkpoint).
baseline: IPM
