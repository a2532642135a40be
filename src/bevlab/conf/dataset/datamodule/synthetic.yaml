# The dataset's LightningDataModule (bevlab.jobs.build_datamodule adds mode, grid and the
# data.* / ablation.* arguments of bevlab.data.datamodule.BEVDataModule).
_target_: bevlab.data.synthetic.SyntheticDataModule
world: ${dataset.world}
root: ${dataset.root}
cache_dir: ${paths.cache_dir}
gen_workers: ${data.gen_workers}
