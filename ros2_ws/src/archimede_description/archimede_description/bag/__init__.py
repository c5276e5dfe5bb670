"""The recording format, once, at the bottom of the stack: MCAP files with rosbag2 Jazzy's
conventions (`writer`), their `ros2msg` schema texts (`schema`) and QoS metadata (`qos`).

Why here and not in the recorder's package: the recorder (archimede_bringup) is not the only
writer; the re-simulation and the blind drive cases (archimede_fidelity) write the same files, and
a package may only use what lies below it. Plain data, no rclpy.
"""
