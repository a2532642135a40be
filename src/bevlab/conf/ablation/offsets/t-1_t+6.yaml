# @package ablation.targets
# Table 3.8 (thesis default): t' in t-1 .. t+6.
offsets: [-1, 0, 1, 2, 3, 4, 5, 6]
