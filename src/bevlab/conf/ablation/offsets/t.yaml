# @package ablation.targets
# Table 3.8: render into the reference frame only.
offsets: [0]
