"""Driver control-cycle rate against the fake bus (separate process, real pty) at 1 and 4 Mbit/s.

Beside each measured rate: the wire limit, i.e. the cycles per second the bus could carry if it
did nothing but this cycle's packets back to back (10 bits per byte, return delay 0), and the
ratio achieved / limit. CPU per cycle is the driver process's own CPU time per cycle.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _echo

from archimede_description import load_rover
from archimede_driver import protocol as p
from archimede_driver.wheel_driver import GOAL_BLOCK, STATE_BLOCK, DriverConfig, WheelDriver

SECONDS = 1.5
REPEATS = 3
RESULTS = Path(__file__).resolve().parent / "results" / "bench_driver_cycle.json"


def wire_bytes_per_cycle(ids: list[int], fast: bool) -> float:
    """Bytes on the wire per cycle: the goals' sync write, the state read and its replies (the
    driver's whole cycle: health rides in the state block)."""
    goal = p.sync_write(*GOAL_BLOCK, {i: bytes(GOAL_BLOCK[1]) for i in ids})
    state_req = p.sync_read(*STATE_BLOCK, ids, fast=fast)
    n = STATE_BLOCK[1]
    if fast:
        state_rep = len(p.encode_fast_status([(i, 0, bytes(n)) for i in ids]))
    else:
        state_rep = len(ids) * len(p.encode_status(1, 0, bytes(n)))
    return len(goal) + len(state_req) + state_rep


def round_trip_floor(samples: int = 500) -> float:
    """Median s for 15 bytes to a trivial echo process on a pty and back: the host's own latency."""
    import serial

    with tempfile.TemporaryDirectory() as tmp:
        link = Path(tmp) / "echo"
        echo = _echo.start(link)
        try:
            port = serial.Serial(str(link), 1_000_000, timeout=1.0)
            times = []
            for _ in range(samples):
                t = time.perf_counter()
                port.write(bytes(15))
                port.read(15)
                times.append(time.perf_counter() - t)
            port.close()
        finally:
            echo.kill()
            echo.wait()
    return sorted(times)[len(times) // 2]


def measure(rover, baud: int, fast: bool, realtime: bool = False) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        link = Path(tmp) / "opencr"
        bus = subprocess.Popen(
            [sys.executable, "-m", "archimede_driver.fakebus_cli", "--link", str(link), "--baud", str(baud)]
            + (["--realtime"] if realtime else []),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            end = time.monotonic() + 20
            while not link.exists() and time.monotonic() < end:
                time.sleep(0.05)
            driver = WheelDriver(
                rover, DriverConfig(port=str(link), baudrate=baud, fast_read=fast, rate_hz=1000)
            )
            now = time.monotonic()
            driver.set_command([0.1, 0.1, -0.1, -0.1], [1.0] * 4, now)
            for _ in range(20):  # connect, configure, warm up
                driver.step(time.monotonic())
            assert driver.connected, driver.message
            cycles, lost = 0, 0
            t0, c0 = time.perf_counter(), time.process_time()
            while time.perf_counter() - t0 < SECONDS:
                now = time.monotonic()
                driver.set_command([0.1, 0.1, -0.1, -0.1], [1.0] * 4, now)
                sample = driver.step(now)
                cycles += 1
                lost += sample is None or not all(sample.fresh)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            driver.shutdown()
        finally:
            bus.terminate()
            bus.wait(timeout=10)
    ids = [j.motor_id for j in driver.joints]
    per_cycle = wire_bytes_per_cycle(ids, fast)
    limit = baud / (10 * per_cycle)
    rate = cycles / wall
    return {
        "baud": baud,
        "read": "fast sync read" if fast else "sync read",
        "bus": "fake bus, real-time scheduling asked" if realtime else "fake bus as shipped",
        "wire_bytes_per_cycle": round(per_cycle, 1),
        "rate_hz": round(rate, 1),
        "wire_limit_hz": round(limit, 1),
        "ratio_to_wire_limit": round(rate / limit, 3),
        "cpu_ms_per_cycle": round(1e3 * cpu / cycles, 3),
        "cpu_share_of_cycle": round(cpu / wall, 3),
        "incomplete_cycles": lost,
        "cycles": cycles,
    }


def main() -> int:
    rover = load_rover()
    floor = round_trip_floor()
    # The fake bus as shipped, and (the same run) its responder at real-time priority where the machine
    # grants it: real motors are not scheduled by the host, so the second isolates the driver's own cost.
    cases = [(baud, fast, rt) for baud in (1_000_000, 4_000_000) for fast in (True, False)
             for rt in (False, True)]
    # Interleaved repeats, best kept: other work on a shared machine only ever slows a run down.
    runs = {case: [measure(rover, *case) for _ in range(1)] for case in cases}
    for _ in range(REPEATS - 1):
        for case in cases:
            runs[case].append(measure(rover, *case))
    rows = []
    for case in cases:
        best = max(runs[case], key=lambda r: r["rate_hz"])
        best["rate_hz_of_runs"] = sorted(r["rate_hz"] for r in runs[case])
        rows.append(best)
    for r in rows:
        # What the wire allows once each cycle also pays the host's pty round trip.
        wire_s = 1.0 / r["wire_limit_hz"]
        r["wire_plus_round_trip_limit_hz"] = round(1.0 / (wire_s + floor), 1)
        r["ratio_to_wire_plus_round_trip"] = round(r["rate_hz"] / r["wire_plus_round_trip_limit_hz"], 3)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    # Other work on the machine slows the fake bus (a Python process) more than the wire would.
    load = [round(x, 2) for x in os.getloadavg()]
    summary = {
        "seconds_per_run": SECONDS,
        "runs_per_case": REPEATS,
        "load_average": load,
        "cpus": os.cpu_count(),
        "pty_round_trip_ms": round(1e3 * floor, 3),
        "cases": rows,
    }
    RESULTS.write_text(json.dumps(summary, indent=2) + "\n")
    for r in rows:
        head = f"{r['baud'] / 1e6:.0f} Mbit/s {r['read']:>15}, {r['bus']}"
        limit = f"{r['wire_limit_hz']:7.1f} Hz wire limit ({r['ratio_to_wire_limit']:.2f})"
        rate = f"{r['rate_hz']:7.1f} Hz of a {limit}"
        cpu = f"{r['cpu_ms_per_cycle']:.3f} ms CPU/cycle"
        with_rtt = f"{r['ratio_to_wire_plus_round_trip']:.2f} of wire + round trip"
        print(f"{head}: {rate}, {with_rtt}, {cpu}, {r['incomplete_cycles']} incomplete of {r['cycles']}")
    print(f"pty round trip to a trivial echo process: {1e3 * floor:.3f} ms (median)")
    print(f"load average {load} on {os.cpu_count()} CPUs; wrote {RESULTS}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
