"""Two processes exchange every custom interface over real DDS (Fast DDS, loopback)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

PEERS = Path(__file__).resolve().parent / "peers"

pytestmark = pytest.mark.dds


def _json_lines(text: str) -> dict:
    out: dict = {}
    for line in text.splitlines():
        line = line.strip()
        if line.startswith("{"):
            out.update(json.loads(line))
    return out


def test_custom_messages_and_service_cross_processes(ros_env):
    listener = subprocess.Popen([sys.executable, str(PEERS / "msgs_listener.py"), "40"], env=ros_env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    talker = subprocess.Popen([sys.executable, str(PEERS / "msgs_talker.py"), "40"], env=ros_env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t_out, t_err = talker.communicate(timeout=90)
    l_out, l_err = listener.communicate(timeout=90)
    assert listener.returncode == 0, f"listener saw too little:\n{l_out}\n{l_err}"
    assert talker.returncode == 0, f"talker got no service reply:\n{t_out}\n{t_err}"
    got = _json_lines(l_out)
    assert got["drive"] == {"mode": 1, "vx": 0.25, "vy": -0.125, "wz": 0.5, "frame": "base_link"}
    assert got["wheels"] == {"steer": [0.1, -0.2, 0.3, -0.4], "rate": [1.5, 2.5, -3.5, 4.5]}
    assert got["status"] == {"mode": 2, "feasible": False, "modified": True, "wheel": "rl", "limit": 2,
                             "icr": [-0.36, 1.25]}
    assert got["tf"] == {"parent": "odom", "child": "base_link", "x": 1.75}
    assert got["service"] == {"mode": 4}
    reply = _json_lines(t_out)["replies"][0]
    assert reply == {"success": False, "mode": 0, "message": "refused by test peer"}


def test_tf_message_matches_upstream_definition():
    """The stand-in tf2_msgs/TFMessage has upstream's one field, so its type hash is upstream's."""
    from tf2_msgs.msg import TFMessage

    fields = TFMessage.get_fields_and_field_types()
    assert fields == {"transforms": "sequence<geometry_msgs/TransformStamped>"}
