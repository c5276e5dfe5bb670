"""Driver control-cycle rate against the fake bus (separate process, real pty) at 1 and 4 Mbit/s.

Beside each measured rate: the wire limit, i.e. the cycles per second the bus could carry if it
did nothing but this cycle's packets back to back (10 bits per byte, return delay 0), and the
ratio achieved / limit. CPU per cycle is the driver process's own CPU time per cycle.

Two ways of driving the bus, measured in the same run: bus-bound (the driver asked for more
cycles than the wire carries keeps one request in flight and decodes a reply while the next
request is on the wire) against one request at a time (the baseline: the host's work between
reply and request idles the wire). And two schedulings: as a user runs them, and with the driver
and the responder at real-time priority where the machine grants it (the real motors are another
computer, and an HIL host would run its driver so), which takes other work on a shared machine out
of the figure.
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
from archimede_driver.wheel_driver import DriverConfig, WheelDriver, cycle_wire_s

SECONDS = 1.5
REPEATS = 3
RESULTS = Path(__file__).resolve().parent / "results" / "bench_driver_cycle.json"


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


def _scheduling(realtime: bool) -> bool:
    """This process's scheduling for the next measurement; True if real-time was granted."""
    try:
        if realtime:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
        else:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (OSError, AttributeError):
        return False
    return realtime


def measure(rover, baud: int, fast: bool, realtime: bool, bus_bound: bool) -> dict:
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
            granted = _scheduling(realtime)  # after the bus started: its engine must not inherit it
            driver = WheelDriver(
                # 1000 Hz is above what the wire carries (bus-bound); 100 Hz, the shipped rate, is not,
                # so the driver sends one request at a time though this loop steps it back to back.
                rover, DriverConfig(port=str(link), baudrate=baud, fast_read=fast,
                                    rate_hz=1000 if bus_bound else 100)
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
            _scheduling(False)
            bus.terminate()
            bus.wait(timeout=10)
    ids = [j.motor_id for j in driver.joints]
    cycle_s = cycle_wire_s(ids, baud, fast)
    per_cycle = cycle_s * baud / 10  # bytes, 10 bits each
    limit = 1.0 / cycle_s
    rate = cycles / wall
    return {
        "baud": baud,
        "read": "fast sync read" if fast else "sync read",
        "scheduling": "driver and responder real-time" if realtime else "as a user runs them",
        "requests": "bus-bound, one in flight while decoding" if bus_bound else "one at a time",
        "driver_realtime_granted": granted,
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
    cases = [(baud, fast, rt, bound) for baud in (1_000_000, 4_000_000) for fast in (True, False)
             for rt in (False, True) for bound in (True, False)]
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
    by_case = dict(zip(cases, rows, strict=True))
    gains = {f"{b / 1e6:.0f} Mbit/s {'fast ' if f else ''}sync read, "
             f"{'real-time' if rt else 'as a user runs them'}":
             round(by_case[(b, f, rt, True)]["rate_hz"] / by_case[(b, f, rt, False)]["rate_hz"], 3)
             for (b, f, rt, bound) in cases if bound}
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
        "bus_bound_over_one_at_a_time": gains,  # same run, same machine state
    }
    RESULTS.write_text(json.dumps(summary, indent=2) + "\n")
    for r in rows:
        head = f"{r['baud'] / 1e6:.0f} Mbit/s {r['read']:>15}, {r['requests']}, {r['scheduling']}"
        limit = f"{r['wire_limit_hz']:7.1f} Hz wire limit ({r['ratio_to_wire_limit']:.2f})"
        rate = f"{r['rate_hz']:7.1f} Hz of a {limit}"
        cpu = f"{r['cpu_ms_per_cycle']:.3f} ms CPU/cycle"
        with_rtt = f"{r['ratio_to_wire_plus_round_trip']:.2f} of wire + round trip"
        print(f"{head}: {rate}, {with_rtt}, {cpu}, {r['incomplete_cycles']} incomplete of {r['cycles']}")
    for what, gain in gains.items():
        print(f"bus-bound / one request at a time, {what}: {gain:.2f} x the cycle rate")
    print(f"pty round trip to a trivial echo process: {1e3 * floor:.3f} ms (median)")
    print(f"load average {load} on {os.cpu_count()} CPUs; wrote {RESULTS}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
