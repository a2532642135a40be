# python -m bevlab.audit.calibration [overrides]: the non-learned baselines of a synthetic
# world (the dataset of conf/train.yaml's composition) beside the thesis' Table 3.1 / 3.2.
defaults:
  - train
  - _self_

task_name: calibration
calibration:
  name: null            # reports/calibration/<name>/; null: the dataset's name
  split: val
