# the thesis' loss for this dataset
defaults:
  - weighted_ce
