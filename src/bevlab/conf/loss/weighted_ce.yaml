terms:
  ce:
    term: {_target_: bevlab.losses.WeightedCE, class_weights: null, estimate_weights: true}
    weight: 1.0
