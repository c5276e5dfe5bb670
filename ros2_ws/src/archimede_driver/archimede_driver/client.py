"""A Protocol 2.0 master on a serial port: one transaction at a time, typed failures, counters.

One transaction at a time on the line, but a sync read may be left in flight
(`begin_sync_read` / `finish_sync_read`) so the host works while its bytes are on the wire.

The same code drives a real OpenCR (USB CDC passthrough, /dev/ttyACM0) and the fake bus's
pseudo-terminal. Every reply is awaited with a deadline computed from the wire: the request's
and the expected replies' bytes at the baud, the devices' return delay, and a margin for the
USB round trip. Late or garbled bytes are counted and skipped, never raised past this layer
as anything but a `CommunicationError` or a `StatusError`.
"""

from __future__ import annotations

import functools
import os
import select
import termios
import time
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import serial

from archimede_driver import protocol as p
from archimede_driver.fakebus import wire_time

DEFAULT_MARGIN = 0.015  # s: USB CDC round trip plus scheduling jitter on the host
MAX_MARGIN = 0.1  # s: the most the learnt reply latency may stretch a deadline to
WRITE_TIMEOUT = 1.0  # s a full output buffer may hold a write up


class ReplyLatency:
    """How late the bus's replies come beyond their wire time, learnt as TCP learns its round trip
    (RFC 6298: a smoothed mean plus four mean deviations): a host that a loaded machine schedules
    late gets deadlines that still catch the replies, never shorter than the configured margin nor
    longer than MAX_MARGIN. A timeout counts as a late sample, so deadlines widen when replies go
    missing and narrow again as they come in."""

    def __init__(self, floor: float):
        self.floor = floor
        self.mean, self.deviation = floor / 2.0, floor / 4.0

    @property
    def margin(self) -> float:
        return min(max(self.mean + 4.0 * self.deviation, self.floor), MAX_MARGIN)

    def sample(self, extra: float) -> None:
        extra = min(max(extra, 0.0), MAX_MARGIN)
        self.deviation += (abs(extra - self.mean) - self.deviation) / 4.0
        self.mean += (extra - self.mean) / 8.0


class CommunicationError(p.ProtocolError):
    pass


class NoReply(CommunicationError):
    def __init__(self, motor_ids: Sequence[int], what: str):
        self.motor_ids = tuple(motor_ids)
        super().__init__(f"no reply from motor(s) {list(motor_ids)} to {what}")


class PortError(CommunicationError):
    """The port itself failed: unplugged, not there, or not a tty."""


@dataclass(frozen=True)
class _Request:
    """A request on the wire: whose replies it awaits, and by when they are due."""

    ids: tuple[int, ...]
    what: str
    params: int | None  # the replies' parameter count, when known
    probe: bool
    sent: float  # monotonic s when it left
    due: float  # s of wire time (and return delays) until its last reply is complete


@dataclass(frozen=True)
class _SyncRead:
    address: int
    length: int
    ids: tuple[int, ...]
    fast: bool

    @property
    def what(self) -> str:
        """How errors name this read."""
        return f"{'fast ' if self.fast else ''}sync read {self.address}/{self.length}"


class DynamixelClient:
    def __init__(
        self,
        port: str,
        baudrate: int,
        margin: float = DEFAULT_MARGIN,
        return_delay: float = 500e-6,
        retries: int = 1,
    ):
        self.port_name = port
        self.baudrate = baudrate
        self.margin = margin  # the least a reply is waited for beyond its wire time
        self.latency = ReplyLatency(margin)
        self.return_delay = return_delay  # s per reply, until the motors are set to answer at once
        self.decoder = p.PacketDecoder()
        self.timeouts: Counter[int] = Counter()
        self.status_errors: Counter[int] = Counter()
        self.late_replies = 0  # replies that came after their request had timed out (discarded)
        self._queued = b""  # packets without a reply, sent together with the next request
        self._late_until: float | None = None  # a timed-out request's reply may still come until then
        self._in_flight: _Request | None = None  # a sync read sent, its replies not gathered yet
        self._gathered: dict[int, p.Packet] | NoReply | None = None  # its outcome, if the bus was needed
        self._reading: _SyncRead | None = None  # the sync read begun and not finished
        self.retries = retries
        self.serial = self._open_port(port, baudrate)

    def _open_port(self, port: str, baudrate: int):
        try:
            return serial.Serial(port, baudrate, timeout=0, write_timeout=1.0)
        except (serial.SerialException, OSError, ValueError) as err:
            raise PortError(f"cannot open {port} at {baudrate} bit/s: {err}") from err

    def _read_within(self, left: float) -> bytes:
        """What the line brings within `left` seconds, as soon as it brings anything (b"" if nothing
        came). Waits on the descriptor: setting pyserial's timeout would reconfigure the tty."""
        fd = self.serial.fileno()
        ready, _, _ = select.select([fd], [], [], left)
        # Straight from the descriptor, as _write: what is there (pyserial's read costs a tenth of
        # a cycle's wire time at 1 Mbit/s in ioctls and bookkeeping).
        if not ready:
            return b""
        try:
            return os.read(fd, 4096)
        except BlockingIOError:  # woken, then nothing there after all
            return b""

    @property
    def corrupt_packets(self) -> int:
        return len(self.decoder.errors)

    def close(self) -> None:
        try:
            self.serial.close()
        except (serial.SerialException, OSError):
            pass

    # ---- transactions ---------------------------------------------------------------------------
    def _drain_late_reply(self) -> None:
        """After a timeout, wait (at most one margin) for the missing reply and throw it away: a reply
        too late for its own request must never be taken for the next one's."""
        until, self._late_until = self._late_until, None
        decoder = p.PacketDecoder()
        while (left := until - time.monotonic()) > 0.0:
            try:
                if decoder.feed(self._read_within(left)):
                    self.late_replies += 1
                    return
            except (serial.SerialException, OSError, termios.error, ValueError) as err:
                raise PortError(f"{self.port_name}: read failed: {err}") from err

    def _send(self, frame: bytes) -> None:
        if self._in_flight is not None:  # another transaction needs the line: take its replies first
            try:
                self._gathered = self._gather(self._in_flight)
            except NoReply as err:
                self._gathered = err
            self._in_flight = None
        if self._late_until is not None:
            self._drain_late_reply()
        frame, self._queued = self._queued + frame, b""
        try:
            self.serial.reset_input_buffer()
            self.decoder.discard()
            self._write(frame)
        except (serial.SerialException, OSError, termios.error) as err:
            raise PortError(f"{self.port_name}: write failed: {err}") from err

    def _write(self, frame: bytes) -> None:
        """Straight to the descriptor (pyserial's write costs more than the bytes' wire time at
        1 Mbit/s); a full output buffer is waited on for at most WRITE_TIMEOUT."""
        fd, view, deadline = self.serial.fileno(), memoryview(frame), time.monotonic() + WRITE_TIMEOUT
        while view:
            try:
                view = view[os.write(fd, view):]
            except BlockingIOError:
                left = deadline - time.monotonic()
                if left <= 0.0 or not select.select([], [fd], [], left)[1]:
                    raise PortError(f"{self.port_name}: write timed out after {WRITE_TIMEOUT} s") from None

    def _collect(
        self, frame: bytes, ids: Sequence[int], reply_bytes: int, what: str, params: int | None = None,
        probe: bool = False,
    ) -> dict[int, p.Packet]:
        """Send `frame`, gather one status per id until all came or the deadline passed."""
        return self._gather(self._begin(frame, ids, reply_bytes, what, params, probe))

    def _begin(
        self, frame: bytes, ids: Sequence[int], reply_bytes: int, what: str, params: int | None = None,
        probe: bool = False,
    ) -> _Request:
        queued = len(self._queued)  # on the wire before this request
        self._send(frame)
        due = wire_time(queued + len(frame) + reply_bytes, self.baudrate) + len(ids) * self.return_delay
        return _Request(tuple(ids), what, params, probe, time.monotonic(), due)

    def _gather(self, req: _Request) -> dict[int, p.Packet]:
        margin = self.latency.margin
        deadline = req.sent + req.due + margin
        wanted = set(req.ids)
        got: dict[int, p.Packet] = {}
        while wanted - got.keys():
            left = deadline - time.monotonic()
            if left <= 0.0:
                break
            try:
                chunk = self._read_within(left)
            except (serial.SerialException, OSError, termios.error, ValueError) as err:
                raise PortError(f"{self.port_name}: read failed: {err}") from err
            if not chunk:
                continue
            for packet in self.decoder.feed(chunk):
                # A late status to an earlier request can look like this one's: its size gives it away.
                size_differs = req.params is not None and len(packet.params) != req.params
                if size_differs and not (packet.error or 0) & 0x7F:
                    continue
                if packet.is_status and packet.id in wanted and packet.id not in got:
                    got[packet.id] = packet
        missing = [i for i in req.ids if i not in got]
        for i in missing:
            self.timeouts[i] += 1
        if missing:
            if not req.probe:  # a ping is how one learns whether a motor is there at all: not lateness
                self.latency.sample(2.0 * margin)
            self._late_until = time.monotonic() + margin
        else:
            self.latency.sample(time.monotonic() - req.sent - req.due)
        if missing and not got:
            raise NoReply(missing, req.what)
        return got

    def _one(self, frame: bytes, motor_id: int, reply_params: int, what: str,
             probe: bool = False) -> p.Packet:
        """One instruction, one status; a lost or garbled status is asked for once more."""
        for attempt in range(1 + self.retries):
            try:
                packet = self._collect(frame, [motor_id], 11 + reply_params, what, reply_params,
                                       probe)[motor_id]
                break
            except NoReply:
                if attempt == self.retries:
                    raise
        if packet.error and packet.error & 0x7F:
            self.status_errors[motor_id] += 1
        packet.raise_for_error()
        return packet

    def ping(self, motor_id: int) -> tuple[int, int]:
        """(model number, firmware version) of one motor."""
        packet = self._one(p.ping(motor_id), motor_id, 3, "ping", probe=True)
        if len(packet.params) != 3:
            raise CommunicationError(
                f"motor {motor_id}: ping reply has {len(packet.params)} parameters, not 3"
            )
        return packet.params[0] | packet.params[1] << 8, packet.params[2]

    def scan(self, ids: Iterable[int]) -> dict[int, tuple[int, int]]:
        found = {}
        for i in ids:
            try:
                found[i] = self.ping(i)
            except NoReply:
                continue
        return found

    def read(self, motor_id: int, address: int, length: int) -> bytes:
        packet = self._one(p.read(motor_id, address, length), motor_id, length, f"read {address}/{length}")
        if len(packet.params) != length:
            raise CommunicationError(f"motor {motor_id}: read {address} returned {len(packet.params)} bytes")
        return packet.params

    def write(self, motor_id: int, address: int, data: bytes) -> bool:
        """Write and wait for the status; returns the alert bit."""
        return self._one(p.write(motor_id, address, data), motor_id, 0, f"write {address}").alert

    def reboot(self, motor_id: int) -> None:
        self._one(p.reboot(motor_id), motor_id, 0, "reboot")

    def sync_write(self, address: int, length: int, data: Mapping[int, bytes], defer: bool = False) -> None:
        """No status comes back. With defer the packet waits and leaves in the same write as the
        next request (or `flush`): the bytes are back to back on the line, as the passthrough
        would put them, and the other end is woken once."""
        frame = p.sync_write(address, length, data)
        if defer:
            self.queue(frame)
        else:
            self._send(frame)

    def queue(self, frame: bytes) -> None:
        """A packet that gets no status (a sync write built once, sent every cycle): it leaves in
        the same write as the next request."""
        self._queued += frame

    def flush(self) -> None:
        """Send what sync_write(defer=True) left waiting."""
        if self._queued:
            self._send(b"")

    def sync_read(
        self, address: int, length: int, ids: Sequence[int], fast: bool = False
    ) -> dict[int, tuple[int, bytes]]:
        """{id: (error byte, data)} for the motors that answered; NoReply if none did."""
        spec = _SyncRead(address, length, tuple(ids), fast)
        req = self._begin(*self._sync_request(spec))
        try:
            outcome: dict[int, p.Packet] | NoReply = self._gather(req)
        except NoReply as err:
            outcome = err
        return self._sync_replies(spec, outcome)

    def begin_sync_read(self, address: int, length: int, ids: Sequence[int], fast: bool = False) -> None:
        """Send a sync read (with what sync_write(defer=True) left waiting) and return at once: the
        caller works while the bytes are on the wire, then takes the replies with finish_sync_read.
        Any other transaction before that first gathers these replies, so none is lost or mistaken."""
        if self.reading:
            raise RuntimeError("a sync read is already in flight")
        spec = _SyncRead(address, length, tuple(ids), fast)
        self._in_flight = self._begin(*self._sync_request(spec))
        self._reading, self._gathered = spec, None

    @property
    def reading(self) -> bool:
        """A sync read begun and not yet finished."""
        return self._reading is not None

    def finish_sync_read(self, again: bool = False) -> dict[int, tuple[int, bytes]]:
        """The replies to the sync read begun last; NoReply if none came. With `again` the same
        read (and what was queued) leaves the moment these replies are in, before they are decoded."""
        if self._reading is None:
            raise RuntimeError("no sync read in flight")
        spec, self._reading = self._reading, None
        outcome, self._gathered = self._gathered, None
        if self._in_flight is not None:
            req, self._in_flight = self._in_flight, None
            try:
                outcome = self._gather(req)
            except NoReply as err:
                outcome = err
        if again:
            self._in_flight = self._begin(*self._sync_request(spec))
            self._reading = spec
        return self._sync_replies(spec, outcome)

    @staticmethod
    @functools.lru_cache(maxsize=64)  # a cycle's read is the same request every time: built once
    def _sync_request(spec: _SyncRead) -> tuple:
        """_begin's arguments for a sync read: the frame, whose statuses, their bytes and size."""
        what = spec.what
        frame = p.sync_read(spec.address, spec.length, spec.ids, fast=spec.fast)
        n = len(spec.ids)
        if spec.fast:  # one status from the broadcast id carries every motor's block
            return frame, (p.BROADCAST_ID,), 8 + (4 + spec.length) * n, what, (4 + spec.length) * n - 3
        return frame, spec.ids, (11 + spec.length) * n, what, spec.length

    def _sync_replies(self, spec: _SyncRead, outcome) -> dict[int, tuple[int, bytes]]:
        if not spec.fast:
            if isinstance(outcome, NoReply):
                raise outcome
            out = {}
            for i, packet in outcome.items():
                if len(packet.params) != spec.length:
                    self.timeouts[i] += 1
                    continue
                if packet.error and packet.error & 0x7F:
                    self.status_errors[i] += 1
                out[i] = (packet.error or 0, packet.params)
            return out
        if isinstance(outcome, NoReply):
            # One packet carries every motor: losing it loses them all.
            self.timeouts.pop(p.BROADCAST_ID, None)
            for i in spec.ids:
                self.timeouts[i] += 1
            raise NoReply(spec.ids, spec.what) from None
        try:
            blocks = p.parse_fast_status(outcome[p.BROADCAST_ID], [spec.length] * len(spec.ids))
        except p.MalformedPacket as err:
            self.decoder.errors.append(err)
            raise NoReply(spec.ids, spec.what) from err
        return {motor_id: (error, data) for motor_id, error, data in blocks if motor_id in spec.ids}
