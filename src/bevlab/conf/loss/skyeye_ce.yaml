# Weighted CE with SkyEye's KITTI-360-BEV class weights (road ... truck), ignore 255.
terms:
  ce:
    term:
      _target_: bevlab.losses.WeightedCE
      class_weights: [2.5539, 3.8968, 1.9405, 5.6612, 29.7894, 24.0978, 3.7109, 8.2586]
    weight: 1.0
