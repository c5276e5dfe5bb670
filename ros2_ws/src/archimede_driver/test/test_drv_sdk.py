"""ROBOTIS's own SDK (dynamixel-sdk) against the fake bus, and codec parity with the SDK."""

import os
import select
import time
import tty

import dynamixel_sdk as sdk
import pytest

from archimede_driver import control_table as ct
from archimede_driver import protocol as p

POS, LED = ct.reg("present_position"), ct.reg("led")


@pytest.fixture
def sdk_port(fakebus_link):
    port = sdk.PortHandler(str(fakebus_link))
    assert port.openPort() and port.setBaudRate(1_000_000)
    yield port, sdk.PacketHandler(2.0)
    port.closePort()


def test_sdk_ping_read_write(sdk_port):
    port, ph = sdk_port
    model, result, error = ph.ping(port, 3)
    assert (model, result, error) == (1020, sdk.COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 3, LED.address, 1)[0] == sdk.COMM_SUCCESS
    assert ph.read1ByteTxRx(port, 3, LED.address) == (1, sdk.COMM_SUCCESS, 0)
    assert ph.read4ByteTxRx(port, 3, POS.address) == (2048, sdk.COMM_SUCCESS, 0)
    # An EEPROM write under torque is refused with the Access error number.
    ph.write1ByteTxRx(port, 3, ct.reg("torque_enable").address, 1)
    result, error = ph.write1ByteTxRx(port, 3, ct.reg("operating_mode").address, 1)
    assert result == sdk.COMM_SUCCESS and error == p.AccessError.code


def test_sdk_sync_write_sync_read_and_bulk_read(sdk_port):
    port, ph = sdk_port
    goal = ct.reg("goal_position")
    writer = sdk.GroupSyncWrite(port, ph, goal.address, 4)
    for i in (1, 2):
        assert writer.addParam(i, list(goal.encode(1000 + i)))
    assert writer.txPacket() == sdk.COMM_SUCCESS
    reader = sdk.GroupSyncRead(port, ph, goal.address, 4)
    for i in (1, 2):
        reader.addParam(i)
    assert reader.txRxPacket() == sdk.COMM_SUCCESS
    assert [reader.getData(i, goal.address, 4) for i in (1, 2)] == [1001, 1002]
    bulk = sdk.GroupBulkRead(port, ph)
    assert bulk.addParam(1, goal.address, 4) and bulk.addParam(2, ct.reg("id").address, 1)
    assert bulk.txRxPacket() == sdk.COMM_SUCCESS
    assert bulk.getData(1, goal.address, 4) == 1001 and bulk.getData(2, ct.reg("id").address, 1) == 2


def test_sdk_fast_sync_read_parses_our_fast_status(sdk_port):
    port, ph = sdk_port
    reader = sdk.GroupSyncRead(port, ph, ct.reg("id").address, 1)
    for i in (4, 5, 6):
        reader.addParam(i)
    assert reader.fastSyncRead() == sdk.COMM_SUCCESS
    assert [reader.getData(i, ct.reg("id").address, 1) for i in (4, 5, 6)] == [4, 5, 6]


@pytest.fixture
def captured():
    """An SDK port whose bytes we read raw from the other end of a pty."""
    master, slave = os.openpty()
    tty.setraw(slave)
    port = sdk.PortHandler(os.ttyname(slave))
    port.openPort()
    port.setBaudRate(1_000_000)

    def take() -> bytes:
        port.is_using = False  # the SDK's *Tx calls keep the port busy for an Rx that never comes here
        ready, _, _ = select.select([master], [], [], 1.0)
        return os.read(master, 4096) if ready else b""

    def give(data: bytes) -> None:
        os.write(master, data)

    take.give = give
    yield port, sdk.PacketHandler(2.0), take
    port.closePort()
    os.close(master)
    os.close(slave)


def test_sdk_instruction_bytes_equal_ours(captured):
    port, ph, take = captured
    # dynamixel-sdk 4.1.0 (Python) drops its own stuffing (txPacket ignores addStuffing's result), so
    # a payload containing FF FF FD goes out unstuffed; our decoder still reads what it meant.
    ph.write4ByteTxOnly(port, 7, 116, 0x00FDFFFF)
    sent = take()
    assert p.decode_packet(sent) == p.decode_packet(p.write(7, 116, (0x00FDFFFF).to_bytes(4, "little")))
    assert (got := p.PacketDecoder().feed(sent)) and got[0].params == bytes([116, 0, 0xFF, 0xFF, 0xFD, 0])
    ph.write1ByteTxOnly(port, 7, 65, 1)
    assert take() == p.write(7, 65, b"\x01")
    ph.readTx(port, 7, 132, 4)
    assert take() == p.read(7, 132, 4)
    ph.syncReadTx(port, 126, 10, [1, 2, 3], 3, False)
    assert take() == p.sync_read(126, 10, [1, 2, 3])
    ph.syncReadTx(port, 126, 10, [1, 2, 3], 3, True)
    assert take() == p.sync_read(126, 10, [1, 2, 3], fast=True)
    ph.syncWriteTxOnly(port, 104, 4, [1, 10, 0, 0, 0, 2, 20, 0, 0, 0], 10)
    assert take() == p.sync_write(104, 4, {1: bytes([10, 0, 0, 0]), 2: bytes([20, 0, 0, 0])})
    ph.bulkReadTx(port, [1, 132, 0, 4, 0, 2, 146, 0, 1, 0], 10, False)
    assert take() == p.bulk_read([(1, 132, 4), (2, 146, 1)])
    ph.bulkReadTx(port, [1, 132, 0, 4, 0, 2, 146, 0, 1, 0], 10, True)
    assert take() == p.bulk_read([(1, 132, 4), (2, 146, 1)], fast=True)
    ph.reboot(port, 9)
    assert take() == p.reboot(9)
    ph.action(port, 9)
    assert take() == p.action(9)


def test_sdk_parser_accepts_our_status_packets(captured):
    port, ph, take = captured
    cases = [(1, 0, b"\xa6\x00\x00\x00"), (5, 0x86, b""), (2, 0, b"\xff\xff\xfd\x00\xff\xff\xfd")]
    for motor_id, error, params in cases:
        take.give(b"\x00\x13" + p.encode_status(motor_id, error, params))  # garbage first
        port.setPacketTimeoutMillis(200)
        rx, result = ph.rxPacket(port, False)
        assert result == sdk.COMM_SUCCESS
        assert (rx[4], rx[8], bytes(rx[9 : 9 + len(params)])) == (motor_id, error, params)


def test_sdk_parses_our_fast_sync_read_reply(captured):
    port, ph, take = captured
    blocks = [(3, 0, b"\x01\x02"), (4, 0x80, b"\x03\x04")]
    take.give(p.encode_fast_status(blocks))
    port.setPacketTimeoutMillis(200)
    data, result, _ = ph.fastSyncReadRx(port, p.BROADCAST_ID, 2 * (2 + 4))
    assert result == sdk.COMM_SUCCESS
    assert (data[1], bytes(data[2:4]), data[6], data[7], bytes(data[8:10])) == (
        3,
        b"\x01\x02",
        0x80,
        4,
        b"\x03\x04",
    )


def test_garbage_that_looks_like_a_long_packet_does_not_swallow_the_next_ping(sdk_port):
    """A header claiming 255 bytes, then nothing: the motors give up on it after a moment of silence
    and resynchronise, so the SDK's next ping is answered and a reboot still works."""
    port, ph = sdk_port
    port.writePort(list(b"\xff\xff\xfd\x00\x01\xff\x00\x03\x84"))  # LEN 255, then silence
    time.sleep(0.05)  # the silence: an SDK ping sent at once could time out behind a loaded host's wake-up
    model, result, error = ph.ping(port, 5)
    assert (model, result, error) == (1020, sdk.COMM_SUCCESS, 0)
    assert ph.reboot(port, 5) == (sdk.COMM_SUCCESS, 0)
    assert ph.ping(port, 5)[1] == sdk.COMM_SUCCESS
