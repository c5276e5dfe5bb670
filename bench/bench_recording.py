"""Recording throughput: JointState at high rate through DDS into `archimede record`, against the
raw MCAP writer alone (the same writer fed pre-serialized messages in a loop) as the baseline.

Run: scripts/run.sh python bench/bench_recording.py [--seconds S]
Writes bench/results/recording.json and prints it.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _results import publish
from mcap.reader import make_reader

from archimede_description.bag.qos import Qos, to_yaml
from archimede_description.bag.schema import ros2msg_text
from archimede_description.bag.writer import RecordingWriter, Topic

RESULTS = Path(__file__).resolve().parent / "results" / "recording.json"
TYPE = "sensor_msgs/msg/JointState"

TALKER = '''
import sys, time
import rclpy
from sensor_msgs.msg import JointState
from archimede_description.names import JOINT_NAMES
rclpy.init()
node = rclpy.create_node("bench_talker")
pub = node.create_publisher(JointState, "/joint_states", 1000)
deadline = time.monotonic() + 30
while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
    time.sleep(0.05)
time.sleep(0.5)
msg = JointState(name=list(JOINT_NAMES), position=[0.0] * 8, velocity=[0.0] * 8, effort=[0.0] * 8)
period = 1.0 / float(sys.argv[2]) if float(sys.argv[2]) > 0 else 0.0
end = time.monotonic() + float(sys.argv[1])
n = 0
next_at = time.monotonic()
while time.monotonic() < end:
    msg.position[0] = float(n)
    pub.publish(msg)
    n += 1
    if period:
        next_at += period
        delay = next_at - time.monotonic()
        if delay > 0:
            time.sleep(delay)
print(n, flush=True)
time.sleep(1.0)
'''


def _joint_state_bytes() -> bytes:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from archimede_description.names import JOINT_NAMES

    return serialize_message(JointState(name=list(JOINT_NAMES), position=[0.1] * 8, velocity=[0.2] * 8,
                                        effort=[0.3] * 8))


def raw_writer(seconds: float, tmp: Path) -> dict:
    data = _joint_state_bytes()
    writer = RecordingWriter(tmp / "raw.mcap")
    writer.add_topic(Topic("/joint_states", TYPE, ros2msg_text(TYPE).encode(), to_yaml([Qos()])))
    n, t0 = 0, time.perf_counter()
    end = t0 + seconds
    while time.perf_counter() < end:
        for _ in range(1000):
            writer.write("/joint_states", data, time.time_ns())
        n += 1000
    writer.close()
    elapsed = time.perf_counter() - t0
    return {"messages": n, "seconds": elapsed, "msgs_per_s": n / elapsed,
            "MB_per_s": n * len(data) / elapsed / 1e6, "message_bytes": len(data),
            "file_bytes": (tmp / "raw.mcap").stat().st_size}


def through_dds(seconds: float, rate_hz: float, tmp: Path, env: dict) -> dict:
    path = tmp / f"dds_{int(rate_hz)}.mcap"
    log = (tmp / f"rec_{int(rate_hz)}.log").open("w")
    recorder = subprocess.Popen([sys.executable, "-m", "archimede_bringup.cli", "record", "/joint_states",
                                 "-o", str(path)], env=env, stdout=log, stderr=subprocess.STDOUT)
    talker = subprocess.run([sys.executable, "-c", TALKER, str(seconds), str(rate_hz)], env=env,
                            capture_output=True, text=True, timeout=seconds + 60)
    published = int(talker.stdout.split()[0])
    recorder.send_signal(signal.SIGINT)
    recorder.wait(timeout=60)
    with path.open("rb") as f:
        stats = make_reader(f).get_summary().statistics
    span = (stats.message_end_time - stats.message_start_time) / 1e9
    size = len(_joint_state_bytes())
    return {"offered_hz": rate_hz or "as fast as the talker can", "published": published,
            "recorded": stats.message_count, "recorded_fraction": stats.message_count / published,
            "span_s": span, "msgs_per_s": stats.message_count / span,
            "MB_per_s": stats.message_count * size / span / 1e6}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=4.0)
    args = p.parse_args(argv)
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(150 + random.randrange(60))  # private: no other traffic in the figures
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        baseline = raw_writer(args.seconds, tmp)
        dds = [through_dds(args.seconds, hz, tmp, env) for hz in (1000.0, 5000.0, 0.0)]
    result = {
        "what": "JointState (8 joints) recording throughput; baseline = raw MCAP writer alone, same process",
        "cores": os.cpu_count(),
        "raw_writer": baseline,
        "through_dds": dds,
        # Paced runs are bounded by the offered rate; the flood shows the recorder's ceiling.
        "flood_vs_raw_writer": round(dds[-1]["msgs_per_s"] / baseline["msgs_per_s"], 3),
        "lossless_at_offered_hz": [r["offered_hz"] for r in dds[:-1] if r["recorded_fraction"] == 1.0],
    }
    publish(RESULTS, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
