"""Inverse kinematics of every Archimede driving mode within the steering limits, and odometry."""
