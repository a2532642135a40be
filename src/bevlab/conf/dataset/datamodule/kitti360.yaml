# KITTI-360's LightningDataModule (see synthetic.yaml for the arguments every one gets).
_target_: bevlab.data.kitti360.Kitti360DataModule
root: ${dataset.root}
labels_root: ${dataset.labels_root}
class_names: ${dataset.class_names}
size: ${dataset.image_size}
camera_height: ${dataset.camera_height}
camera_pitch: ${dataset.camera_pitch}
label_resolution: ${dataset.label_resolution}
depth_source: ${dataset.depth_source}
pv_root: ${dataset.pv_root}
pv_source: ${dataset.pv_source}
pv_format: ${dataset.pv_format}
pv_to_bev: ${dataset.pv_to_bev}
fraction_rule: ${dataset.fraction_rule}
