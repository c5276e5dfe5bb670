"""The stack's topic and service names, defined once: the contract between its processes.

Every node, tool and test names a topic through these (a test holds that no package code spells
one out). Frames are in `names`.
"""

# Commands, teleop -> kinematics -> driver
CMD_VEL = "/cmd_vel"
DRIVE_COMMAND = "/drive_command"
SET_MODE = "~/set_mode"  # the kinematics node's service: /kinematics/set_mode
JOY = "/joy"
WHEEL_COMMANDS = "/wheel_commands"
KINEMATICS_STATUS = "/kinematics/status"
# State, driver -> kinematics -> anyone
JOINT_STATES = "/joint_states"
ODOM = "/odom"
TF = "/tf"
TF_STATIC = "/tf_static"
DIAGNOSTICS = "/diagnostics"
ROBOT_DESCRIPTION = "/robot_description"
# The simulator's
CLOCK = "/clock"
GROUND_TRUTH_ODOM = "/ground_truth/odom"
GROUND_TRUTH_JOINT_STATES = "/ground_truth/joint_states"
IMU = "/imu"
# What the simulator runs on (terrain, start, rover description, fitted model), latched: the
# recorder writes it into a recording's metadata, the re-simulation reads it back.
SIM_SCENARIO = "/sim/scenario"
# The re-simulation writes what it simulated under this prefix, same types: /resim/joint_states, ...
RESIM_PREFIX = "/resim"
