"""How late the fake buses answer, beyond the wire, idle and beside two CPU-bound processes.

A real XM430 with return delay 0 answers a Ping within microseconds of the wire carrying it: the
round trip on the bus is the request's and the reply's bytes at the baud (24 bytes, 0.24 ms at
1 Mbit/s), so the hardware adds nothing beyond the wire time. Measured here in one run, for
`archimede fakebus` and `archimede sim serve` as shipped, each idle and then with two
`while True: pass` processes beside it: Ping round trips on the pty from a plain serial client in
this process, minus the wire time. The same client against a trivial echo process on a pty (no
protocol, no wire wait) is the host's own floor in the same conditions: what any process on this
machine, a real OpenCR's host included, pays to be woken.
"""

from __future__ import annotations

import argparse
import os
import select
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _echo
import numpy as np
import serial
from _results import publish

from archimede_driver import protocol as p
from archimede_driver.fakebus import wire_time

RESULTS = Path(__file__).resolve().parent / "results" / "bench_bus.json"
BAUD = 1_000_000
HOG = "while True: pass"
def _serve(kind: str, link: Path) -> subprocess.Popen:
    if kind == "echo":
        return _echo.start(link, cut=14)  # a ping's reply is 14 bytes
    cmd = {"fakebus": [sys.executable, "-m", "archimede_driver.fakebus_cli", "--link", str(link)],
           "sim": [sys.executable, "-m", "archimede_sim.cli", "serve", "--link", str(link)]}[kind]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    end = time.monotonic() + 120
    while not link.exists():
        if time.monotonic() > end or proc.poll() is not None:
            raise RuntimeError(f"{kind}: no link {link}")
        time.sleep(0.05)
    return proc


def _round_trips(link: Path, n: int, motor_ids) -> list[float]:
    port = serial.Serial(str(link), BAUD, timeout=0)
    fd, out = port.fileno(), []
    try:
        for k in range(n):
            frame = p.ping(motor_ids[k % len(motor_ids)])
            decoder = p.PacketDecoder()
            start = time.perf_counter()
            os.write(fd, frame)
            got = False
            while not got:
                if not select.select([fd], [], [], 1.0)[0]:
                    break
                got = bool(decoder.feed(os.read(fd, 4096)))
            out.append(time.perf_counter() - start if got else float("inf"))
            time.sleep(0.004)  # the driver's cycle leaves the line quiet this long and more
    finally:
        port.close()
    return out


def _stats(values_s, wire_s: float) -> dict:
    a = (np.array(values_s) - wire_s) * 1e3
    lost = int(np.sum(~np.isfinite(a)))
    a = a[np.isfinite(a)]
    return {"beyond_wire_p50_ms": round(float(np.percentile(a, 50)), 3),
            "beyond_wire_p99_ms": round(float(np.percentile(a, 99)), 3),
            "beyond_wire_max_ms": round(float(a.max()), 3), "lost": lost, "n": len(values_s)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pings", type=int, default=1000, help="per case (default 1000)")
    args = parser.parse_args(argv)
    wire = wire_time(len(p.ping(1)) + len(p.encode_status(1, 0, bytes(3))), BAUD)
    figures = {"baud": BAUD, "wire_time_ms": round(wire * 1e3, 3),
               "hardware": "an XM430 at return delay 0 answers within the wire time: 0 ms beyond it",
               "cpus": os.cpu_count(), "cases": {}}
    for kind in ("echo", "fakebus", "sim"):
        for hogs in (0, 2):
            with tempfile.TemporaryDirectory() as tmp:
                link = Path(tmp) / "bus"
                server = _serve(kind, link)
                load = [subprocess.Popen([sys.executable, "-c", HOG], start_new_session=True)
                        for _ in range(hogs)]
                try:
                    trips = _round_trips(link, args.pings, list(range(1, 9)))
                finally:
                    for proc in load:
                        proc.kill()
                    server.terminate()
                    server.wait(timeout=20)
            # The echo process does no protocol work and waits for no wire: it is the host's floor.
            floor = 0.0 if kind == "echo" else wire
            figures["cases"][f"{kind}, {hogs} CPU hogs"] = _stats(trips, floor) | {
                "load_average_1": round(os.getloadavg()[0], 2)}
    cases = figures["cases"]
    for hogs in (0, 2):
        echo = cases[f"echo, {hogs} CPU hogs"]["beyond_wire_p99_ms"]
        for kind in ("fakebus", "sim"):
            case = cases[f"{kind}, {hogs} CPU hogs"]
            case["p99_over_host_floor_p99"] = round(case["beyond_wire_p99_ms"] / max(echo, 1e-3), 2)
    publish(RESULTS, figures)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
