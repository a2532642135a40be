# Motion-aware RendBEV (beyond the thesis): `python src/train.py +motion=flow`.
# A BEV flow head (m/s per cell, on the network's BEV features) is learned through the
# rendering loss alone: each target point at time t + dt is sampled where it was at t,
# q = p - flow(q) dt (the depth renderer's flow_iterations fixed-point steps).
strategy: flow
hidden: 32            # channels of the flow head
smoothness: 0.1       # weight of the total-variation prior on the flow (0: none)
