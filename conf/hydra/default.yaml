run:
  dir: ${paths.output_dir}/${task_name}/runs/${hydra.job.override_dirname}
sweep:
  dir: ${paths.output_dir}/${task_name}/multiruns
  subdir: ${hydra.job.override_dirname}
job:
  chdir: false
  config:
    override_dirname:
      exclude_keys: [trainer.max_steps, ckpt_path]
