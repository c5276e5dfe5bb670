"""The live view's node parameters (see `archimede_description.parameters`)."""

from __future__ import annotations

from archimede_bringup.view.channels import DEFAULT_ADDRESS, DEFAULT_PORT
from archimede_description.parameters import Param, ParameterTable

ROBOT_STATE_PARAMETERS = ParameterTable("robot_state", (
    Param("rate_hz", float, 30.0, "link transforms per second", bounds=(0.1, 1000.0)),
    Param("path_length", int, 2000, "poses kept in each drawn path", bounds=(2, 100000)),
    Param("description", str, "", "rover description file (default: the installed one)"),
))

VIEW_PARAMETERS = ParameterTable("view", (
    Param("address", str, DEFAULT_ADDRESS, "address the Foxglove WebSocket server listens on"),
    Param("port", int, DEFAULT_PORT, "its port (0: any free one)", bounds=(0, 65535)),
))
