paths:
  root_dir: .
  output_dir: ./outputs
  data_dir: ./data
  cache_dir: ./data/cache
trainer:
  accelerator: cpu
  devices: 1
  precision: 32-true
  max_steps: 1000
  ckpt_every: 100
  progress_bar: false
  deterministic: true
  threads: 2
  keep_freed_memory: true
  vis_every: 100
  curve_every: 50
  strategy: auto
  on_nonfinite: stop
  branches: []
logger:
  csv:
    _target_: lightning.pytorch.loggers.CSVLogger
    name: csv
callbacks: {}
dataset:
  datamodule:
    _target_: bevlab.data.synthetic.SyntheticDataModule
    world:
      scheme: nuscenes
      rig: nuscenes_front
      width: 192
      height: 108
      grid_x:
      - 1.0
      - 50.0
      grid_y:
      - 25.0
      - -25.0
      resolution: 0.5
      grid_z:
      - -1.0
      - 3.0
      fps: 2.0
      frames: 12
      seed: 0
      depth_model: large
      depth_presets: v3
      error_reference_width: 896
      world:
        objects:
          traffic_density: 0.65
          mix: nuscenes
      pseudolabels:
        miss_mode: size
        labeller_width: 1333
        size_edges_px:
        - 53.3
        - 160.0
        found_by_size:
        - 0.499
        - 0.827
        - 1.0
      splits:
        train:
          towns: 24
          sequences_per_town: 4
        val:
          towns: 24
          sequences_per_town: 3
        test:
          towns: 24
          sequences_per_town: 3
    root: null
    cache_dir: ./data/cache
    gen_workers: 2
  name: synthetic_nuscenes
  kind: synthetic
  root: null
  multilabel: true
  class_names:
  - drivable_area
  - ped_crossing
  - walkway
  - carpark
  - car
  - truck
  - bus
  - trailer
  - construction_vehicle
  - pedestrian
  - motorcycle
  - bicycle
  - traffic_cone
  - barrier
  object_classes:
  - car
  - truck
  - bus
  - trailer
  - construction_vehicle
  - pedestrian
  - motorcycle
  - bicycle
  - traffic_cone
  - barrier
  object_extent_m:
    car: 1.85
    truck: 2.5
    bus: 2.6
    trailer: 2.5
    construction_vehicle: 2.7
    pedestrian: 0.65
    motorcycle: 0.8
    bicycle: 0.6
    traffic_cone: 0.4
    barrier: 0.5
  grid:
    x:
    - 1.0
    - 50.0
    'y':
    - 25.0
    - -25.0
    resolution: 0.5
    z:
    - -1.0
    - 3.0
  unproj_coarse: 2
  world:
    scheme: nuscenes
    rig: nuscenes_front
    width: 192
    height: 108
    grid_x:
    - 1.0
    - 50.0
    grid_y:
    - 25.0
    - -25.0
    resolution: 0.5
    grid_z:
    - -1.0
    - 3.0
    fps: 2.0
    frames: 12
    seed: 0
    depth_model: large
    depth_presets: v3
    error_reference_width: 896
    world:
      objects:
        traffic_density: 0.65
        mix: nuscenes
    pseudolabels:
      miss_mode: size
      labeller_width: 1333
      size_edges_px:
      - 53.3
      - 160.0
      found_by_size:
      - 0.499
      - 0.827
      - 1.0
    splits:
      train:
        towns: 24
        sequences_per_town: 4
      val:
        towns: 24
        sequences_per_town: 3
      test:
        towns: 24
        sequences_per_town: 3
model:
  _target_: bevlab.models.network.BEVNetwork
  encoder:
    _target_: bevlab.models.backbones.ImageEncoder
    backbone: resnet18
    out_indices:
    - 1
    - 2
    - 3
    out_channels: 64
    merge: sum
    pretrained: false
    weights: null
  view_transformer:
    _target_: bevlab.models.depth_lifting.DepthWeightedLifting
    _partial_: true
    channels: 16
    z_bins: 8
    depth_bins: 48
    depth_range: null
    conv3d_layers: 1
    frame: gravity
    voxel_resolution: null
  decoder:
    _target_: bevlab.models.decoders.ResidualDecoder
    _partial_: true
    width: 32
    dilations:
    - 1
    - 2
    - 4
    - 1
  head:
    _target_: bevlab.models.heads.SegmentationHead
    _partial_: true
  compile: false
renderer:
  _target_: bevlab.render.DepthRenderer
  push: 0.0
  z_band: null
  output: logits
loss:
  terms:
    bce:
      term:
        _target_: bevlab.losses.BalancedBCE
      weight: 1.0
  compile: true
  count_on: pv
ablation:
  targets:
    depth_source: pred
    depth_noise: 0.0
    pv_source: pseudo
    offsets:
    - -1
    - 0
    - 1
    - 2
    - 3
    - 4
    - 5
    - 6
    pose_trans_sigma: 0.0
    pose_rot_sigma: 0.0
  label_fraction: 1.0
task_name: train
experiment: rendbev
mode: rendbev
init_ckpt: null
seed: 1
results_version: 1
optim:
  optimizer:
    _target_: torch.optim.AdamW
    _partial_: true
    lr: 0.002
    weight_decay: 0.0001
  scheduler:
    _target_: bevlab.lit.schedule.warmup_cosine
    _partial_: true
    warmup_fraction: 0.1
data:
  batch_size: 8
  num_workers: 1
  gen_workers: 2
  max_val_samples: null
  curve_samples: 48
  on_error: stop
eval:
  unproj_coarse: 2
  viewpoints: []
profile:
  name: quick
net:
  image_channels: 64
  voxel_channels: 16
  bev_width: 32
  backbone: resnet18
  out_indices:
  - 1
  - 2
  - 3
  conv3d_layers: 1
