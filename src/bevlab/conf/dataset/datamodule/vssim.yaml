# VS-Sim's LightningDataModule (see synthetic.yaml for the arguments every one gets).
_target_: bevlab.data.vssim.VSSimDataModule
root: ${dataset.root}
rigs: ${dataset.world.rig}
class_names: ${dataset.class_names}
tags: ${dataset.carla_tags}
rig_sampler: ${oc.select:dataset.world.rig_sampler,null}
