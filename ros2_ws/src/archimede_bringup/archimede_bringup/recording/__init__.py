"""Recording to MCAP and replaying it, without rosbag2.

The stack runs on ROS 2 from PyPI wheels, where rosbag2 does not exist, so it records and replays
itself. Files follow rosbag2 Jazzy's MCAP conventions so `ros2 bag play`, Foxglove and the `mcap`
tools accept them. Modules without `_node` or `_cli` in their name are the pure core (no rclpy).
"""
