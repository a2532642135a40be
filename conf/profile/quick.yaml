# @package _global_
# CPU minutes: the dataset sizes of dataset/*.yaml, a short schedule.
profile:
  name: quick
