"""Serve a `FakeBus` on a pseudo-terminal, so the driver talks to it like to a real OpenCR.

The server holds the pty's master side and makes a path a symlink to its slave device; the
driver opens that path with pyserial. Replies leave at the time the real bus would finish
sending them (instruction wire time, return delay, reply wire time), and, as the OpenCR's USB
passthrough does, the bus runs at whatever baud the host set on its end of the line.
"""

from __future__ import annotations

import contextlib
import os
import select
import termios
import threading
import time
import tty
from pathlib import Path

from archimede_driver import protocol as p
from archimede_driver.fakebus import FakeBus, wire_time

IDLE_TICK = 2e-3  # s between motor updates while the line is quiet
MAX_PHYSICS_LAG = 10e-3  # s the motors may lag behind while the host keeps the line busy
_SPEEDS = {
    getattr(termios, f"B{rate}"): rate
    for rate in (9600, 57600, 115200, 1000000, 2000000, 3000000, 4000000)
    if hasattr(termios, f"B{rate}")
}


def _readable(fd: int) -> bool:
    try:
        return bool(select.select([fd], [], [], 0.0)[0])
    except (OSError, ValueError):
        return False


def _sleep_until(deadline: float) -> None:
    """Sleep, then spin the last fraction of a millisecond: the OS oversleeps small waits."""
    while True:
        left = deadline - time.monotonic()
        if left <= 0.0:
            return
        time.sleep(left - 3e-4) if left > 6e-4 else time.sleep(0)


class FakeBusServer:
    """Run `bus` behind a pty in a background thread; use as a context manager."""

    def __init__(self, bus: FakeBus, link: str | os.PathLike | None = None):
        self.bus = bus
        self.link = Path(link) if link is not None else None
        self._master: int | None = None
        self._slave: int | None = None
        self._slave_name = ""
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.decoder = p.PacketDecoder()
        self._bus_free_at = 0.0  # the half-duplex line is busy until then

    @property
    def path(self) -> str:
        """What a client opens: the link if one was asked for, else the slave device."""
        return str(self.link) if self.link is not None else self._slave_name

    @property
    def device(self) -> str:
        """The pty's slave device node, e.g. /dev/pts/3."""
        return self._slave_name

    def __enter__(self) -> FakeBusServer:
        if self._thread is None:
            self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def start(self) -> None:
        self._open_pty()
        self._stop.clear()
        self._thread = threading.Thread(target=self._serve, name="fakebus", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._close_pty()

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
            os.replace(tmp, self.link)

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

    def _serve(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                master = self._master
            if master is None:  # unplugged from the host, the motors still run
                time.sleep(IDLE_TICK)
                self.bus.advance(time.monotonic())
                continue
            try:
                ready, _, _ = select.select([master], [], [], IDLE_TICK)
                chunk = os.read(master, 4096) if ready else b""
            except OSError:
                time.sleep(IDLE_TICK)
                continue
            now = time.monotonic()
            for packet in self.decoder.feed(chunk):
                if not packet.is_status:
                    self._answer(master, packet, now)
            # Physics when the host is not waiting for us, or when it has fallen too far behind.
            if not _readable(master) or time.monotonic() - self.bus.now > MAX_PHYSICS_LAG:
                self.bus.advance(time.monotonic())

    def _answer(self, master: int, packet: p.Packet, arrived: float) -> None:
        baud = self._host_baud() or self.bus.baudrate
        # The instruction's own bytes take this long on the real wire before a device can act.
        n_bytes = len(p.encode_instruction(packet.id, packet.instruction, packet.params))
        done = max(arrived, self._bus_free_at) + wire_time(n_bytes, baud)
        replies = self.bus.handle(packet, done, host_baud=self._host_baud(), advance=False)
        self._bus_free_at = done + (replies[-1].after if replies else 0.0)
        for reply in replies:
            _sleep_until(done + reply.after)
            try:
                os.write(master, reply.data)
            except OSError:
                return
