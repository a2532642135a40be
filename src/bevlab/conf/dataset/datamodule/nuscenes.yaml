# nuScenes' LightningDataModule (see synthetic.yaml for the arguments every one gets).
_target_: bevlab.data.nuscenes.NuScenesDataModule
root: ${dataset.root}
version: ${dataset.version}
labels_root: ${dataset.labels_root}
size: ${dataset.image_size}
depth_source: ${dataset.depth_source}
pv_source: ${dataset.pv_source}
target_frames: ${dataset.target_frames}
