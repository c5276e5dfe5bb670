"""Driver control-cycle rate against the fake bus (separate process, real pty) at 1 and 4 Mbit/s.

Beside each measured rate: the wire limit, i.e. the cycles per second the bus could carry if it
did nothing but this cycle's packets back to back (10 bits per byte, return delay 0), and the
ratio achieved / limit. CPU per cycle is the driver process's own CPU time per cycle.

Two ways of driving the bus, measured in the same run: bus-bound (the driver asked for more
cycles than the wire carries keeps one request in flight and decodes a reply while the next
request is on the wire) against one request at a time (the baseline: the host's work between
reply and request idles the wire). Two schedulings: as shipped (the driver's `thread_priority` and
the responder's default, SCHED_FIFO where the machine grants it, as ros2_control's controller manager
does) and both at normal scheduling (`thread_priority` 0, `--priority 0`). And at 1 Mbit/s each of
those beside two CPU-bound processes as well, on the same 2 cores: the busy machine the stack ships for.
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _echo

from archimede_description import load_rover
from archimede_driver.parameters import driver_parameters
from archimede_driver.scheduling import request_fifo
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


HOGS = 2  # CPU-bound processes beside the loaded runs, one per core of the machine CI runs on


@contextlib.contextmanager
def fake_bus_beside(rover, baud: int, shipped: bool, hogs: int):
    """`archimede fakebus` on a link of its own, `hogs` CPU-bound processes beside it, and this
    thread scheduled as the driver node schedules its cycle (as shipped, or `thread_priority` 0 with
    the bus at `--priority 0`). Yields the link and whether real-time priority was granted."""
    priority = driver_parameters(rover).defaults()["thread_priority"] if shipped else 0
    hog_procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(hogs)]
    with tempfile.TemporaryDirectory() as tmp:
        link = Path(tmp) / "opencr"
        bus = subprocess.Popen(
            [sys.executable, "-m", "archimede_driver.fakebus_cli", "--link", str(link), "--baud", str(baud)]
            + ([] if shipped else ["--priority", "0"]),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            end = time.monotonic() + 20
            while not link.exists() and time.monotonic() < end:
                time.sleep(0.05)
            yield link, request_fifo(priority).granted
        finally:
            request_fifo(0)
            bus.terminate()
            bus.wait(timeout=10)
            for hog in hog_procs:
                hog.kill()
                hog.wait()


def measure(rover, baud: int, fast: bool, shipped: bool, bus_bound: bool, hogs: int) -> dict:
    with fake_bus_beside(rover, baud, shipped, hogs) as (link, granted):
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
    ids = [j.motor_id for j in driver.joints]
    cycle_s = cycle_wire_s(ids, baud, fast)
    per_cycle = cycle_s * baud / 10  # bytes, 10 bits each
    limit = 1.0 / cycle_s
    rate = cycles / wall
    return {
        "baud": baud,
        "read": "fast sync read" if fast else "sync read",
        "scheduling": "as shipped" if shipped else "normal scheduling",
        "cpu_bound_processes_beside": hogs,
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


def fresh_at_shipped_rate(rover, shipped: bool, seconds: float = 4.0) -> dict:
    """At the shipped 100 Hz, paced, beside HOGS CPU-bound processes: the share of joint readings
    whose Realtime Tick moved since the last one (real motors: all; a fake whose motors' firmware
    falls behind on a busy machine: fewer)."""
    with fake_bus_beside(rover, rover.motors.baudrate, shipped, HOGS) as (link, _):
        driver = WheelDriver(rover, DriverConfig(port=str(link), baudrate=rover.motors.baudrate))
        period = 1.0 / driver.config.rate_hz
        for _ in range(30):  # connect, configure, warm up
            driver.step(time.monotonic())
            time.sleep(period)
        readings = fresh = 0
        t0 = due = time.monotonic()
        while time.monotonic() - t0 < seconds:
            now = time.monotonic()
            driver.set_command([0.1, 0.1, -0.1, -0.1], [1.0] * 4, now)
            sample = driver.step(now)
            readings += len(driver.joints)
            fresh += sum(sample.fresh) if sample is not None else 0
            due += period
            time.sleep(max(0.0, due - time.monotonic()))
        driver.shutdown()
    return {"scheduling": "as shipped" if shipped else "normal scheduling",
            "cpu_bound_processes_beside": HOGS, "rate_hz": driver.config.rate_hz, "readings": readings,
            "fresh": fresh, "stale_share": round(1 - fresh / readings, 4) if readings else None}


def main() -> int:
    rover = load_rover()
    floor = round_trip_floor()
    cases = [(baud, fast, shipped, bound, hogs) for baud in (1_000_000, 4_000_000) for fast in (True, False)
             for shipped in (True, False) for bound in (True, False)
             for hogs in ((0, HOGS) if baud == 1_000_000 else (0,))]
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
             f"{'as shipped' if sh else 'normal scheduling'}, {h} CPU-bound beside":
             round(by_case[(b, f, sh, True, h)]["rate_hz"] / by_case[(b, f, sh, False, h)]["rate_hz"], 3)
             for (b, f, sh, bound, h) in cases if bound}
    freshness = [fresh_at_shipped_rate(rover, shipped) for _ in range(2) for shipped in (True, False)]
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
        "readings_at_the_shipped_rate": freshness,
    }
    RESULTS.write_text(json.dumps(summary, indent=2) + "\n")
    for r in rows:
        head = (f"{r['baud'] / 1e6:.0f} Mbit/s {r['read']:>15}, {r['requests']}, {r['scheduling']}, "
                f"{r['cpu_bound_processes_beside']} CPU-bound beside")
        limit = f"{r['wire_limit_hz']:7.1f} Hz wire limit ({r['ratio_to_wire_limit']:.2f})"
        rate = f"{r['rate_hz']:7.1f} Hz of a {limit}"
        cpu = f"{r['cpu_ms_per_cycle']:.3f} ms CPU/cycle"
        with_rtt = f"{r['ratio_to_wire_plus_round_trip']:.2f} of wire + round trip"
        print(f"{head}: {rate}, {with_rtt}, {cpu}, {r['incomplete_cycles']} incomplete of {r['cycles']}")
    for what, gain in gains.items():
        print(f"bus-bound / one request at a time, {what}: {gain:.2f} x the cycle rate")
    for f in freshness:
        print(f"{f['rate_hz']:.0f} Hz paced, {f['scheduling']}, {f['cpu_bound_processes_beside']} CPU-bound "
              f"beside: {f['readings'] - f['fresh']} of {f['readings']} readings stale "
              f"({100 * f['stale_share']:.1f} %)")
    print(f"pty round trip to a trivial echo process: {1e3 * floor:.3f} ms (median)")
    print(f"load average {load} on {os.cpu_count()} CPUs; wrote {RESULTS}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
