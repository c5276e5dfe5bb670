"""Serve a `FakeBus` on a pseudo-terminal, so the driver talks to it like to a real OpenCR.

The server holds the pty's master side and makes a path a symlink to its slave device; the
driver opens that path with pyserial. Replies leave at the time the real bus would finish
sending them (instruction wire time, return delay, reply wire time), and, as the OpenCR's USB
passthrough does, the bus runs at whatever baud the host set on its end of the line.

The thread that answers never runs the motors' physics: like the real motor's protocol side it
only reads the latest present values from the bus's `MotorLink`. A bus with an engine of its own
gets a physics thread beside it (`EngineRunner`); `bus_host` puts the two in separate processes,
which is how `archimede fakebus` and `archimede sim serve` run, so a busy physics or interpreter
never delays a reply. A partial packet whose rest does not come within `RX_IDLE` is dropped and the
receiver resynchronises on the bytes after its header, as a device's receiver does.

Run as a program (`python -m archimede_driver.fakebus_server --motors-fd N ...`) it is the
responder process `bus_host` starts: the bus on a link another process's engine drives.
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import math
import os
import select
import signal
import sys
import termios
import threading
import time
import tty
from pathlib import Path

from archimede_description.arguments import integer
from archimede_driver import protocol as p
from archimede_driver.fakebus import FakeBus, wire_time
from archimede_driver.motor_link import EngineRunner, MotorLink
from archimede_driver.scheduling import MAX_PRIORITY, RESPONDER_PRIORITY, request_fifo

IDLE_TICK = 5e-3  # s between refreshes of the present values (watchdogs, temperatures) on a quiet line
SPIN_S = 60e-6  # s of a reply's wait spun rather than slept (about what a sleep overshoots)
RX_IDLE = 3e-3  # s of silence inside a packet after which a device gives up on it (estimate)
ENGINE_CHUNK = 2e-3  # s of motor time a physics thread steps between publications
_SPEEDS = {
    getattr(termios, f"B{rate}"): rate
    for rate in (9600, 57600, 115200, 1000000, 2000000, 3000000, 4000000)
    if hasattr(termios, f"B{rate}")
}


class LinkInUse(OSError):
    """Another bus serves on this path: two stacks must not share (or steal) one link."""


def _wait_until(deadline: float) -> None:
    """Wait until the wire would have carried the reply: asleep, but for the last SPIN_S, which a
    sleep overshoots (the timer's slack and the wake-up). Spinning any longer, or sched_yield, makes
    this process a CPU user the scheduler then serves last on a busy machine (measured: later
    replies, not earlier ones)."""
    left = deadline - time.monotonic()
    if left > SPIN_S:
        time.sleep(left - SPIN_S)
    while time.monotonic() < deadline:
        pass


def engine_chunk(period: float) -> float:
    """Whole firmware periods adding up to at least ENGINE_CHUNK."""
    return max(1, math.ceil(ENGINE_CHUNK / period - 1e-9)) * period


class FakeBusServer:
    """Run `bus` behind a pty in a background thread; use as a context manager."""

    def __init__(self, bus: FakeBus, link: str | os.PathLike | None = None):
        self.bus = bus
        self.link = Path(link) if link is not None else None
        self._master: int | None = None
        self._slave: int | None = None
        self._slave_name = ""
        self._claim: int | None = None
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._lock = threading.Lock()
        self.decoder = p.PacketDecoder()
        self._bus_free_at = 0.0  # the half-duplex line is busy until then
        self._last_byte = 0.0
        self._engine = None
        self.runner: EngineRunner | None = None

    @property
    def path(self) -> str:
        """What a client opens: the link if one was asked for, else the slave device."""
        return str(self.link) if self.link is not None else self._slave_name

    @property
    def device(self) -> str:
        """The pty's slave device node, e.g. /dev/pts/3."""
        return self._slave_name

    def __enter__(self) -> FakeBusServer:
        if not self._threads:
            self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def start(self) -> None:
        self._claim_link()
        try:
            self._open_pty()
        except OSError:
            self._release_link()
            raise
        self._stop.clear()
        if self.bus.engine is not None:  # the bus's own engine: stepped beside us, never by us
            self._engine = self.bus.detach_engine()
            self.runner = EngineRunner(self._engine, self.bus.link, engine_chunk(self._engine.physics_step),
                                       nice=0)  # the motors' firmware: never behind other programs by choice
            self._threads.append(threading.Thread(target=self.runner.run, args=(self._stop,),
                                                  name="fakebus-physics", daemon=True))
        self._threads.append(threading.Thread(target=self._serve, name="fakebus", daemon=True))
        for thread in self._threads:
            thread.start()

    def stop(self) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=2.0)
        self._threads = []
        if self._engine is not None:
            self.bus.engine, self._engine = self._engine, None
        with self._lock:
            self._close_pty()
        self._release_link()

    def wait(self) -> None:
        """Block until stopped (by stop() from another thread)."""
        self._stop.wait()

    def unplug(self) -> None:
        """The USB cable is pulled: the device node disappears and the client's port fails."""
        with self._lock:
            self._close_pty()

    def inject(self, noise: bytes) -> None:
        """Put raw bytes on the line towards the host (noise, a babbling device)."""
        with self._lock:
            if self._master is not None:
                os.write(self._master, noise)

    def replug(self) -> None:
        with self._lock:
            self._open_pty()

    # ---- the link: one bus per path ------------------------------------------------------------
    def _claim_link(self) -> None:
        """Hold a lock beside the link for as long as we serve: a second server on the same path
        fails naming the first instead of taking its link over."""
        if self.link is None:
            return
        lock = self.link.with_name(self.link.name + ".lock")
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = os.read(fd, 32).decode("ascii", "replace").strip() or "unknown"
            os.close(fd)
            raise LinkInUse(f"{self.link} is in use by another bus (pid {owner}); give this one another "
                            "path") from None
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        self._claim = fd

    def _release_link(self) -> None:
        if self._claim is None:
            return
        with contextlib.suppress(FileNotFoundError):
            self.link.with_name(self.link.name + ".lock").unlink()
        os.close(self._claim)
        self._claim = None

    def _open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        self._master, self._slave = master, slave
        self._slave_name = os.ttyname(slave)
        self.decoder = p.PacketDecoder()
        if self.link is not None:
            tmp = self.link.with_name(self.link.name + ".tmp")
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
            os.symlink(self._slave_name, tmp)
            os.replace(tmp, self.link)  # ours: we hold the link's lock

    def _close_pty(self) -> None:
        if self.link is not None:
            with contextlib.suppress(FileNotFoundError):
                if self.link.is_symlink() and os.readlink(self.link) == self._slave_name:
                    self.link.unlink()
        for fd in (self._master, self._slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = None

    def _host_baud(self) -> int | None:
        try:
            speed = termios.tcgetattr(self._slave)[5]
        except (termios.error, TypeError, OSError):
            return None
        return _SPEEDS.get(speed)

    # ---- the protocol side ------------------------------------------------------------------------
    def _serve(self) -> None:
        refreshed = 0.0
        while not self._stop.is_set():
            with self._lock:
                master = self._master
            now = time.monotonic()
            # The firmware's own clockwork (watchdogs, heat) on a quiet line; every request refreshes
            # too, so after a reply the next request is waited for at once, not behind this.
            if now - refreshed >= IDLE_TICK and not self.decoder.pending:
                self.bus.refresh()
                refreshed = now
            if master is None:  # unplugged from the host, the motors still run
                time.sleep(IDLE_TICK)
                continue
            timeout = IDLE_TICK
            if self.decoder.pending:
                timeout = min(timeout, max(0.0, self._last_byte + RX_IDLE - now))
            try:
                ready, _, _ = select.select([master], [], [], timeout)
                chunk = os.read(master, 4096) if ready else b""
            except OSError:
                time.sleep(IDLE_TICK)
                continue
            now = time.monotonic()
            if chunk:
                self._last_byte = now
            packets = self.decoder.feed(chunk)
            if not chunk and self.decoder.pending and now - self._last_byte >= RX_IDLE:
                packets += self.decoder.expire()
            for packet in packets:
                if not packet.is_status:
                    self._answer(master, packet, now)
                    refreshed = time.monotonic()  # handle() took the latest present values

    def _answer(self, master: int, packet: p.Packet, arrived: float) -> None:
        host_baud = self._host_baud()
        baud = host_baud or self.bus.baudrate
        # The instruction's own bytes take this long on the real wire before a device can act.
        n_bytes = len(p.encode_instruction(packet.id, packet.instruction, packet.params))
        done = max(arrived, self._bus_free_at) + wire_time(n_bytes, baud)
        replies = self.bus.handle(packet, host_baud=host_baud)
        self._bus_free_at = done + (replies[-1].after if replies else 0.0)
        for reply in replies:
            _wait_until(done + reply.after)
            try:
                os.write(master, reply.data)
            except OSError:
                return


# ---- the responder process of bus_host ---------------------------------------------------------
def _die_with_parent() -> None:
    """The responder must not outlive the process whose engine it serves."""
    import ctypes

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def main(argv: list[str] | None = None) -> int:
    from archimede_driver.fault_control import parse_ids, serve_control

    parser = argparse.ArgumentParser(prog="fakebus_server", description="the responder of a fake bus")
    parser.add_argument("--motors-fd", type=int, required=True, help="memfd of the MotorLink")
    parser.add_argument("--link", required=True)
    parser.add_argument("--ids", type=parse_ids, required=True)
    parser.add_argument("--baud", type=int, required=True)
    parser.add_argument("--control", help="Unix datagram socket for fault injection")
    parser.add_argument("--priority", type=integer("--priority", low=0, high=MAX_PRIORITY),
                        default=RESPONDER_PRIORITY, help="SCHED_FIFO priority of the responder (0: normal)")
    parser.add_argument("--name", default="fakebus", help="how to sign the start-up line")
    args = parser.parse_args(argv)
    _die_with_parent()
    parent = os.getppid()
    bus = FakeBus(args.ids, args.baud, link=MotorLink.attach(args.motors_fd))
    server = FakeBusServer(bus, link=args.link)
    # Threads inherit the policy: asked for here, it covers the thread that answers.
    scheduling = request_fifo(args.priority)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: server._stop.set())
    try:
        server.start()
    except OSError as err:
        print(f"{args.name}: cannot serve on {args.link}: {err}", file=sys.stderr, flush=True)
        return 2
    control = None
    if args.control:
        control = threading.Thread(target=serve_control, args=(server, args.control, server._stop),
                                   daemon=True)
        control.start()
    print(f"{args.name}: {len(args.ids)} motors ({', '.join(sorted({d.table.model for d in bus.devices}))}, "
          f"ids {args.ids}) at {args.baud} bit/s on {args.link}"
          f" -> {server.device} ({scheduling.detail})", flush=True)
    while not server._stop.wait(0.5):
        if os.getppid() != parent:
            break
    server.stop()
    if control is not None:
        control.join(timeout=1.0)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
