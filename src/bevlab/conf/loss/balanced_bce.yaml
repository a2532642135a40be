terms:
  bce:
    term: {_target_: bevlab.losses.BalancedBCE}
    weight: 1.0
