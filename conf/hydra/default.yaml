# Stable run directories: experiment name + a hash of the overrides, so that rerunning the
# same command resumes (checkpoints/last.ckpt) instead of starting over.
run:
  dir: ${paths.output_dir}/${task_name}/${experiment}/${overrides_hash:${hydra.job.override_dirname}}
sweep:
  dir: ${paths.output_dir}/${task_name}/multirun
  subdir: ${experiment}/${overrides_hash:${hydra.job.override_dirname}}
job:
  chdir: false
  config:
    override_dirname:
      exclude_keys: [trainer.progress_bar, data.num_workers, data.gen_workers, paths.output_dir, paths.cache_dir, model.compile, loss.compile, trainer.keep_freed_memory]
