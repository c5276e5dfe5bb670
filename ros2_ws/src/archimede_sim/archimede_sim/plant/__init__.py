"""The simulated rover behind the bus: what the closed loop (`sim serve`) and re-simulation run.

`engine` is the fake bus's motor engine on the model (the firmware loops, the engine thread, the
odometry frame); `fitted` loads a fidelity-fitted model into it; `scenario_record` says in a
recording what a run was made on; `node` is the thin ROS node publishing the ground truth.
"""
