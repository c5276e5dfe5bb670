"""The re-simulated drive as an MCAP recording: the stack's topics under topics.RESIM_PREFIX.

Same types as the recording's (their schemas and offered QoS copied from it, so any reader that
decodes the recording decodes this), messages encoded by mcap-ros2-support from plain data, the
file written by the stack's one recording writer (archimede_description.bag.writer: chunks,
indexes, statistics, rosbag2's metadata), so `archimede bag check`, rosbags and Foxglove take it.
Header stamps are on the recording's stack clock; log times are the recording's log clock
(drive_log.Drive.log_time), so opened beside the recording both line up. The file also carries
what it was made from (metadata `archimede.resim`) and the simulator's set-up when the recording
had one (`archimede.sim`, copied).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from archimede_description import topics
from archimede_description.names import FRAME_BASE, FRAME_ODOM
from archimede_fidelity.drive_log import JOINTS, Drive, DriveLogError, TopicInfo

WRITER = "archimede_fidelity.resim"
# output -> (recorded topic it re-simulates, the type it must have)
OUTPUTS = {
    "joint_states": (topics.JOINT_STATES, "sensor_msgs/msg/JointState"),
    "wheel_commands": (topics.WHEEL_COMMANDS, "archimede_msgs/msg/WheelCommands"),
    "odom": (topics.ODOM, "nav_msgs/msg/Odometry"),
    "ground_truth": (topics.GROUND_TRUTH_ODOM, "nav_msgs/msg/Odometry"),
    "imu": (topics.IMU, "sensor_msgs/msg/Imu"),
}


def _stamp(t: float) -> dict:
    ns = int(round(t * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _quaternion(yaw: float, pitch: float, roll: float) -> dict:
    from archimede_sim.plant.engine import quaternion_zyx

    x, y, z, w = quaternion_zyx(yaw, pitch, roll)
    return {"x": x, "y": y, "z": z, "w": w}


def _vec(x=0.0, y=0.0, z=0.0) -> dict:
    return {"x": float(x), "y": float(y), "z": float(z)}


def messages(name: str, series) -> list[tuple[float, dict]]:
    """(stamp, message as plain data) for every sample of one output."""
    from archimede_description import WHEELS

    v, out = series.values, []
    for k, t in enumerate(series.t):
        head = {"stamp": _stamp(float(t)), "frame_id": ""}
        if name == "joint_states":
            names = [j for j in JOINTS if f"{j}.position" in v and math.isfinite(v[f"{j}.position"][k])]
            msg = {
                "header": head,
                "name": names,
                **{f: [float(v[f"{j}.{f}"][k]) for j in names] for f in ("position", "velocity", "effort")},
            }
        elif name == "wheel_commands":
            msg = {
                "header": {**head, "frame_id": FRAME_BASE},
                "steer_angle": [float(v[f"steer_{w}"][k]) for w in WHEELS],
                "wheel_rate": [float(v[f"rate_{w}"][k]) for w in WHEELS],
            }
        elif name in ("odom", "ground_truth"):
            pitch, roll = (float(v[a][k]) if a in v else 0.0 for a in ("pitch", "roll"))
            msg = {
                "header": {**head, "frame_id": FRAME_ODOM},
                "child_frame_id": FRAME_BASE,
                "pose": {
                    "pose": {
                        "position": _vec(v["x"][k], v["y"][k], v["z"][k] if "z" in v else 0.0),
                        "orientation": _quaternion(float(v["yaw"][k]), pitch, roll),
                    },
                    "covariance": [0.0] * 36,
                },
                "twist": {
                    "twist": {"linear": _vec(v["vx"][k], v["vy"][k]), "angular": _vec(0, 0, v["wz"][k])},
                    "covariance": [0.0] * 36,
                },
            }
        else:  # imu: orientation in the odom frame's axes has no yaw to give; pitch and roll as simulated
            msg = {
                "header": {**head, "frame_id": FRAME_BASE},
                "orientation": _quaternion(0.0, float(v["pitch"][k]), float(v["roll"][k])),
                "orientation_covariance": [0.0] * 9,
                "angular_velocity": _vec(v["wx"][k], v["wy"][k], v["wz"][k]),
                "angular_velocity_covariance": [0.0] * 9,
                "linear_acceleration": _vec(v["ax"][k], v["ay"][k], v["az"][k]),
                "linear_acceleration_covariance": [0.0] * 9,
            }
        out.append((float(t), msg))
    return out


def _schema_for(drive: Drive, wanted_type: str) -> TopicInfo | None:
    return next((i for i in drive.topics.values() if i.type_name == wanted_type), None)


def write_resim_bag(path: Path, drive: Drive, resim, about: dict) -> dict[str, int]:
    """The re-simulation's outputs as /resim/... topics in a new MCAP at `path`; returns the
    message count per topic written. Outputs whose type the recording has no schema for are left out
    (and said so in the returned counts' absence)."""
    from mcap_ros2._dynamic import serialize_dynamic

    from archimede_description.bag.writer import RecordingWriter, Topic, library

    writer = RecordingWriter(path, library=library(WRITER))
    counts: dict[str, int] = {}
    try:
        writer.add_metadata(
            "archimede.resim", {k: v if isinstance(v, str) else json.dumps(v) for k, v in about.items()}
        )
        if drive.scenario is not None and drive.scenario_source == "metadata":
            _copy_setup(writer, drive)
        streams = []
        for name, series in resim.outputs.items():
            if series is None or not len(series) or name not in OUTPUTS:
                continue
            recorded, type_name = OUTPUTS[name]
            info = drive.topics.get(recorded) or _schema_for(drive, type_name)
            if info is None or info.type_name != type_name:
                continue
            topic = topics.RESIM_PREFIX + recorded
            writer.add_topic(
                Topic(
                    topic,
                    info.type_name,
                    info.schema_data,
                    info.offered_qos_profiles,
                    info.type_hash,
                    info.schema_encoding,
                )
            )
            encode = serialize_dynamic(info.type_name, info.schema_data.decode())[info.type_name]
            msgs = messages(name, series)
            log = drive.log_time(np.array([t for t, _ in msgs]))
            streams += [
                (int(round(lg * 1e9)), topic, encode(m)) for lg, (_, m) in zip(log, msgs, strict=True)
            ]
            counts[topic] = len(msgs)
        for log_ns, topic, data in sorted(streams, key=lambda s: s[0]):
            writer.write(topic, data, max(log_ns, 0))
    finally:
        writer.close()
    return counts


def _copy_setup(writer, drive: Drive) -> None:
    """The recording's simulator set-up record, as it has it."""
    from mcap.reader import make_reader

    from archimede_sim.plant.scenario_record import METADATA_NAME

    try:
        with open(drive.source, "rb") as f:
            for record in make_reader(f).iter_metadata():
                if record.name == METADATA_NAME:
                    writer.add_metadata(record.name, dict(record.metadata))
                    return
    except (OSError, ValueError) as exc:
        raise DriveLogError(f"{drive.source}: its set-up record became unreadable: {exc}") from None
