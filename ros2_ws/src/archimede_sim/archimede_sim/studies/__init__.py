"""The paper's studies on the model: drops, the obstacle, the Section 3.5 sweeps.

Scenarios (initial states and runners), the terrain grids, the friction synthesis, the indices of
eqs. (10)-(11) (`metrics`), the sweeps and the figures; the real drop measurement under `data/`.
Above `model`, below `plant`; no bus, no ROS.
"""
