# Stable job directories: the task, the experiment's name and the run key
# (bevlab.config.config_hash of the resolved config, without the keys that only change
# speed), so that rerunning the same job, however its command is spelt, finds its directory
# again; training runs override this with the run store's (conf/train.yaml, bevlab.runs).
run:
  dir: ${paths.output_dir}/${task_name}/${experiment}/${run_key:}
sweep:
  dir: ${paths.output_dir}/${task_name}/multirun
  subdir: ${experiment}/${run_key:}
job:
  name: ${task_name}     # the log file: <run dir>/<task_name>.log
  chdir: false
