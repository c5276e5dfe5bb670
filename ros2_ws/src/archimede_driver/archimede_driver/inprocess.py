"""The driver's client on a fake bus in the same process: the protocol's bytes, no pseudo-terminal.

Why: re-running a recorded drive (archimede_fidelity's resim) or making one (its blind drive
cases) puts the real driver core on the simulated motors many times over, on simulated time.
Over a pty each run would take its drive's wall time and its replies the machine's scheduling;
here each request the driver sends is decoded, executed by the `FakeBus` at the bus's clock
(`now()`, which also steps its engine there), and the status packets come straight back as bytes,
deterministically. Everything above the serial line is the driver's own (`DynamixelClient`: packet
building, status parsing, retries, counters); the wire's time is not modelled (the motors answer
within the same instant of simulated time). A reply that does not come (a motor the bus does not
have) costs its real timeout, as on a line.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from archimede_driver import protocol as p
from archimede_driver.client import DEFAULT_MARGIN, DynamixelClient
from archimede_driver.fakebus import FakeBus


class _Line:
    """The serial port's stand-in: the bus's replies, waiting to be read."""

    def __init__(self) -> None:
        self.inbox = bytearray()

    def reset_input_buffer(self) -> None:
        self.inbox.clear()

    def close(self) -> None:
        self.inbox.clear()


class InProcessClient(DynamixelClient):
    """A Protocol 2.0 master whose line is `bus`, stepped to `now()` at every request."""

    def __init__(self, bus: FakeBus, now: Callable[[], float], baudrate: int | None = None,
                 margin: float = DEFAULT_MARGIN, **options):
        self._bus, self._now = bus, now
        self._requests = p.PacketDecoder()
        super().__init__("in-process", baudrate or bus.baudrate, margin=margin, **options)

    def _open_port(self, port: str, baudrate: int) -> _Line:
        return _Line()

    def _write(self, frame: bytes) -> None:
        for packet in self._requests.feed(frame):
            for reply in self._bus.handle(packet, self._now(), host_baud=self.baudrate):
                self.serial.inbox += reply.data

    def _read_within(self, left: float) -> bytes:
        if not self.serial.inbox:
            time.sleep(max(0.0, left))  # nothing more will come: the request times out, as on a line
            return b""
        data = bytes(self.serial.inbox)
        self.serial.inbox.clear()
        return data


def opener(bus: FakeBus, now: Callable[[], float]):
    """What `WheelDriver(open_client=...)` takes: a client on `bus` whatever port it was configured with."""

    def open_client(port: str, baudrate: int, margin: float = DEFAULT_MARGIN) -> InProcessClient:
        return InProcessClient(bus, now, baudrate, margin=margin)

    return open_client
