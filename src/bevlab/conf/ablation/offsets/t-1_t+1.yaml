# @package ablation.targets
# Table 3.8: t' in t-1 .. t+1.
offsets: [-1, 0, 1]
