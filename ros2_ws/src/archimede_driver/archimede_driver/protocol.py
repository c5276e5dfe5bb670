"""Dynamixel Protocol 2.0 packets: framing, CRC, byte stuffing, and a resynchronising decoder.

Pure bytes in, bytes out; no I/O. Both ends of the bus use it: the driver encodes instructions
and decodes status packets, the fake bus the other way round. Anything malformed surfaces as a
`ProtocolError` subclass, never as an IndexError or ValueError from deep inside.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from enum import IntEnum, IntFlag

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
MAX_ID = 252
# Longest LEN field accepted; longer claims are garbage (OpenCR and SDK buffers are 1 KiB).
MAX_LENGTH = 1024
CLEAR_MAGIC = b"\x01\x44\x58\x4c\x22"
ALERT_BIT = 0x80


class Instruction(IntEnum):
    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    FACTORY_RESET = 0x06
    REBOOT = 0x08
    CLEAR = 0x10
    STATUS = 0x55
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83
    FAST_SYNC_READ = 0x8A
    BULK_READ = 0x92
    BULK_WRITE = 0x93
    FAST_BULK_READ = 0x9A


class HardwareError(IntFlag):
    """Hardware Error Status (70) bits; the same bits select Shutdown (63) conditions."""

    INPUT_VOLTAGE = 0x01
    OVERHEATING = 0x04
    MOTOR_ENCODER = 0x08
    ELECTRICAL_SHOCK = 0x10
    OVERLOAD = 0x20


# ---------------------------------------------------------------------------------------------
# Typed errors


class ProtocolError(Exception):
    """Base of everything this module raises."""


class DecodeError(ProtocolError):
    """Bytes that are not a valid packet."""


class CrcError(DecodeError):
    pass


class MalformedPacket(DecodeError):
    pass


class StatusError(ProtocolError):
    """A device answered with a non-zero error number in its status packet."""

    code = 0
    meaning = "unknown error"

    def __init__(self, motor_id: int, alert: bool = False):
        self.motor_id = motor_id
        self.alert = alert
        super().__init__(
            f"motor {motor_id}: {self.meaning} (error {self.code})" + (", alert" if alert else "")
        )


class ResultFail(StatusError):
    code, meaning = 1, "result fail: the instruction could not be processed"


class InstructionError(StatusError):
    code, meaning = 2, "undefined instruction, or action without reg write"


class CrcReported(StatusError):
    code, meaning = 3, "the device received a packet with a bad CRC"


class DataRangeError(StatusError):
    code, meaning = 4, "data outside the register's range"


class DataLengthError(StatusError):
    code, meaning = 5, "data shorter than the register"


class DataLimitError(StatusError):
    code, meaning = 6, "data outside the configured limit"


class AccessError(StatusError):
    code, meaning = 7, "access error: read-only, undefined, or EEPROM locked by torque"


STATUS_ERRORS: dict[int, type[StatusError]] = {
    cls.code: cls
    for cls in (
        ResultFail,
        InstructionError,
        CrcReported,
        DataRangeError,
        DataLengthError,
        DataLimitError,
        AccessError,
    )
}


class UnknownStatusError(StatusError):
    def __init__(self, motor_id: int, code: int, alert: bool = False):
        self.code = code
        self.meaning = f"undocumented error number {code}"
        super().__init__(motor_id, alert)


def status_error(motor_id: int, error_byte: int) -> StatusError | None:
    """The typed error an error byte carries, or None when its error number is 0."""
    code = error_byte & 0x7F
    alert = bool(error_byte & ALERT_BIT)
    if code == 0:
        return None
    cls = STATUS_ERRORS.get(code)
    return cls(motor_id, alert) if cls else UnknownStatusError(motor_id, code, alert)


# ---------------------------------------------------------------------------------------------
# CRC-16 (polynomial 0x8005, initial 0, not reflected)


def _crc_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc16_python(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """The reference: what the compiled `_crc.crc16` computes, byte for byte (a test holds them equal)."""
    table = _CRC_TABLE
    for byte in data:
        crc = ((crc << 8) ^ table[((crc >> 8) ^ byte) & 0xFF]) & 0xFFFF
    return crc


try:  # compiled by the package's build (setup.py): the bus checks every packet on both ends
    from archimede_driver._crc import crc16
except ImportError:  # a source tree nobody built: the same CRC, slower
    crc16 = crc16_python


# ---------------------------------------------------------------------------------------------
# Byte stuffing: FF FF FD inside a packet body becomes FF FF FD FD so it cannot look like a header.


def stuff(body: bytes) -> bytes:
    if b"\xff\xff\xfd" not in body:
        return bytes(body)
    return bytes(body).replace(b"\xff\xff\xfd", b"\xff\xff\xfd\xfd")


def unstuff(body: bytes) -> bytes:
    if b"\xff\xff\xfd\xfd" not in body:
        return bytes(body)
    return bytes(body).replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")


# ---------------------------------------------------------------------------------------------
# Packets


@dataclass(frozen=True)
class Packet:
    """One decoded packet. `error` is None for instructions and the error byte for statuses."""

    id: int
    instruction: int
    params: bytes = b""
    error: int | None = None

    @property
    def is_status(self) -> bool:
        return self.instruction == Instruction.STATUS

    @property
    def alert(self) -> bool:
        return bool(self.error is not None and self.error & ALERT_BIT)

    def raise_for_error(self) -> None:
        if self.error is not None:
            err = status_error(self.id, self.error)
            if err is not None:
                raise err


def _check_id(motor_id: int, allow_broadcast: bool = True) -> None:
    if not (0 <= motor_id <= MAX_ID or (allow_broadcast and motor_id == BROADCAST_ID)):
        raise ValueError(
            f"motor id {motor_id} is outside 0..{MAX_ID}" + (" or 254" if allow_broadcast else "")
        )


def _frame(motor_id: int, body: bytes) -> bytes:
    body = stuff(body)
    length = len(body) + 2
    if length > MAX_LENGTH:
        raise ValueError(f"packet of {length} bytes exceeds the {MAX_LENGTH}-byte limit")
    head = HEADER + bytes((motor_id, length & 0xFF, length >> 8))
    crc = crc16(body, crc16(head))
    return head + body + bytes((crc & 0xFF, crc >> 8))


def encode_instruction(motor_id: int, instruction: int, params: bytes = b"") -> bytes:
    _check_id(motor_id)
    return _frame(motor_id, bytes((int(instruction),)) + bytes(params))


def encode_status(motor_id: int, error: int, params: bytes = b"") -> bytes:
    _check_id(motor_id, allow_broadcast=False)
    return _frame(motor_id, bytes((Instruction.STATUS, error & 0xFF)) + bytes(params))


def encode_fast_status(blocks: Sequence[tuple[int, int, bytes]]) -> bytes:
    """The single status packet of a Fast Sync/Bulk Read: [ERR, ID, data, CRC] per device.

    Each block's CRC is the running CRC of the packet up to it, and the last block's is the
    packet's own. Not stuffed: receivers parse it by position.
    """
    if not blocks:
        raise ValueError("a fast read status needs at least one device")
    length = 1 + sum(4 + len(data) for _, _, data in blocks)
    out = bytearray(HEADER + bytes((BROADCAST_ID, length & 0xFF, length >> 8, Instruction.STATUS)))
    crc, done = 0, 0
    for motor_id, error, data in blocks:
        out += bytes((error & 0xFF, motor_id)) + bytes(data)
        crc = crc16(out[done:], crc)  # running CRC: only the new bytes
        out += bytes((crc & 0xFF, crc >> 8))
        crc, done = crc16(out[-2:], crc), len(out)
    return bytes(out)


def parse_fast_status(packet: Packet, lengths: Sequence[int]) -> list[tuple[int, int, bytes]]:
    """Split a decoded fast-read status into (id, error, data) for data lengths in request order."""
    raw = bytes((packet.error or 0,)) + packet.params + b"\x00\x00"  # the packet CRC closes the last block
    blocks, pos = [], 0
    for n in lengths:
        if pos + 4 + n > len(raw):
            raise MalformedPacket(f"fast read status too short for {len(lengths)} devices")
        blocks.append((raw[pos + 1], raw[pos], raw[pos + 2 : pos + 2 + n]))
        pos += 4 + n
    if pos != len(raw):
        raise MalformedPacket(f"fast read status has {len(raw) - pos} trailing bytes")
    return blocks


def decode_packet(frame: bytes) -> Packet:
    """Decode exactly one complete frame, raising a DecodeError naming what is wrong."""
    frame = bytes(frame)
    if len(frame) < 10:
        raise MalformedPacket(f"{len(frame)} bytes is shorter than the smallest packet (10)")
    if frame[:4] != HEADER:
        raise MalformedPacket(f"header is {frame[:4].hex(' ')}, expected ff ff fd 00")
    length = frame[5] | frame[6] << 8
    if length < 3 or length > MAX_LENGTH:
        raise MalformedPacket(f"length field {length} outside 3..{MAX_LENGTH}")
    if len(frame) != 7 + length:
        raise MalformedPacket(f"length field says {7 + length} bytes, frame has {len(frame)}")
    motor_id = frame[4]
    if motor_id > MAX_ID and motor_id != BROADCAST_ID:
        raise MalformedPacket(f"id {motor_id} is reserved")
    expected = frame[-2] | frame[-1] << 8
    actual = crc16(frame[:-2])
    if expected != actual:
        raise CrcError(f"CRC {expected:04x} on the wire, {actual:04x} computed")
    instruction = frame[7]
    fast_status = instruction == Instruction.STATUS and motor_id == BROADCAST_ID
    body = frame[8:-2] if fast_status else unstuff(frame[8:-2])
    if instruction == Instruction.STATUS:
        if not body:
            raise MalformedPacket("status packet without an error byte")
        return Packet(motor_id, instruction, body[1:], body[0])
    return Packet(motor_id, instruction, body)


class PacketDecoder:
    """Streaming decoder: feed it bytes as they arrive, get complete packets back.

    Garbage before a header is skipped and counted; a bad frame is recorded in `errors` and the
    search restarts one byte after its header, so one corrupted packet costs only itself.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.errors: list[DecodeError] = []
        self.skipped_bytes = 0

    def feed(self, data: bytes) -> list[Packet]:
        self._buf += data
        packets: list[Packet] = []
        buf = self._buf
        while True:
            start = buf.find(HEADER)
            if start < 0:
                keep = _partial_header_suffix(buf)
                self.skipped_bytes += len(buf) - keep
                del buf[: len(buf) - keep]
                return packets
            if start:
                self.skipped_bytes += start
                del buf[:start]
            if len(buf) < 7:
                return packets
            length = buf[5] | buf[6] << 8
            if length < 3 or length > MAX_LENGTH or (buf[4] > MAX_ID and buf[4] != BROADCAST_ID):
                self.errors.append(MalformedPacket(f"implausible header {bytes(buf[:7]).hex(' ')}"))
                self.skipped_bytes += 1
                del buf[:1]
                continue
            total = 7 + length
            if len(buf) < total:
                return packets
            try:
                packets.append(decode_packet(bytes(buf[:total])))
            except DecodeError as err:
                self.errors.append(err)
                self.skipped_bytes += 1
                del buf[:1]
                continue
            del buf[:total]

    @property
    def pending(self) -> int:
        """Bytes held while waiting for the rest of a packet."""
        return len(self._buf)

    def discard(self) -> None:
        """Drop a partial packet (after a timeout: its rest is not coming)."""
        self.skipped_bytes += len(self._buf)
        self._buf.clear()

    def expire(self) -> list[Packet]:
        """The partial packet's rest is not coming (the line went idle): give up on its header and
        search the bytes after it again, as a device's receiver resynchronises. Returns the packets
        found there; whatever is still incomplete stays pending."""
        if not self._buf:
            return []
        self.errors.append(MalformedPacket(f"incomplete packet {bytes(self._buf[:7]).hex(' ')} timed out"))
        self.skipped_bytes += 1
        rest = bytes(self._buf[1:])
        self._buf.clear()
        return self.feed(rest)


def _partial_header_suffix(buf: bytearray) -> int:
    for keep in (3, 2, 1):
        if len(buf) >= keep and buf[-keep:] == HEADER[:keep]:
            return keep
    return 0


# ---------------------------------------------------------------------------------------------
# Instruction builders


def _u16(value: int) -> bytes:
    return int(value).to_bytes(2, "little")


def ping(motor_id: int) -> bytes:
    return encode_instruction(motor_id, Instruction.PING)


def read(motor_id: int, address: int, length: int) -> bytes:
    return encode_instruction(motor_id, Instruction.READ, _u16(address) + _u16(length))


def write(motor_id: int, address: int, data: bytes) -> bytes:
    return encode_instruction(motor_id, Instruction.WRITE, _u16(address) + bytes(data))


def reg_write(motor_id: int, address: int, data: bytes) -> bytes:
    return encode_instruction(motor_id, Instruction.REG_WRITE, _u16(address) + bytes(data))


def action(motor_id: int) -> bytes:
    return encode_instruction(motor_id, Instruction.ACTION)


def reboot(motor_id: int) -> bytes:
    return encode_instruction(motor_id, Instruction.REBOOT)


def factory_reset(motor_id: int, option: int = 0xFF) -> bytes:
    if option not in (0x01, 0x02, 0xFF):
        raise ValueError(f"factory reset option {option:#x} is not 0x01, 0x02 or 0xff")
    return encode_instruction(motor_id, Instruction.FACTORY_RESET, bytes((option,)))


def clear(motor_id: int) -> bytes:
    return encode_instruction(motor_id, Instruction.CLEAR, CLEAR_MAGIC)


def sync_read(address: int, length: int, ids: Iterable[int], fast: bool = False) -> bytes:
    ids = bytes(ids)
    for i in ids:
        _check_id(i, allow_broadcast=False)
    inst = Instruction.FAST_SYNC_READ if fast else Instruction.SYNC_READ
    return encode_instruction(BROADCAST_ID, inst, _u16(address) + _u16(length) + ids)


def sync_write(address: int, length: int, data: Mapping[int, bytes]) -> bytes:
    params = bytearray(_u16(address) + _u16(length))
    for motor_id, value in data.items():
        _check_id(motor_id, allow_broadcast=False)
        if len(value) != length:
            raise ValueError(f"sync write to motor {motor_id}: {len(value)} bytes, expected {length}")
        params.append(motor_id)
        params += value
    return encode_instruction(BROADCAST_ID, Instruction.SYNC_WRITE, bytes(params))


def bulk_read(requests: Iterable[tuple[int, int, int]], fast: bool = False) -> bytes:
    params = bytearray()
    for motor_id, address, length in requests:
        _check_id(motor_id, allow_broadcast=False)
        params += bytes((motor_id,)) + _u16(address) + _u16(length)
    inst = Instruction.FAST_BULK_READ if fast else Instruction.BULK_READ
    return encode_instruction(BROADCAST_ID, inst, bytes(params))


def bulk_write(writes: Iterable[tuple[int, int, bytes]]) -> bytes:
    params = bytearray()
    for motor_id, address, data in writes:
        _check_id(motor_id, allow_broadcast=False)
        params += bytes((motor_id,)) + _u16(address) + _u16(len(data)) + bytes(data)
    return encode_instruction(BROADCAST_ID, Instruction.BULK_WRITE, bytes(params))
