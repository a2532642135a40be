_target_: bevlab.render.DepthRenderer
push: 0.0
z_band: null
output: logits
