"""Protocol 2.0 codec against ROBOTIS's published example packets, and the decoder's resync."""

import pytest

from archimede_driver import protocol as p


def h(text: str) -> bytes:
    return bytes.fromhex(text)


HDR = "ff ff fd 00"

# ROBOTIS e-manual Protocol 2.0 examples (full frames).
VECTORS = [
    (p.ping(1), f"{HDR} 01 03 00 01 19 4e"),
    (p.ping(p.BROADCAST_ID), f"{HDR} fe 03 00 01 31 42"),
    (p.read(1, 132, 4), f"{HDR} 01 07 00 02 84 00 04 00 1d 15"),
    (p.write(1, 116, (512).to_bytes(4, "little")), f"{HDR} 01 09 00 03 74 00 00 02 00 00 ca 89"),
    (p.reg_write(1, 104, (200).to_bytes(4, "little")), f"{HDR} 01 09 00 04 68 00 c8 00 00 00 ae 8e"),
    (p.action(1), f"{HDR} 01 03 00 05 02 ce"),
    (p.reboot(1), f"{HDR} 01 03 00 08 2f 4e"),
    (p.factory_reset(1, 0x01), f"{HDR} 01 04 00 06 01 a1 e6"),
    (p.clear(1), f"{HDR} 01 08 00 10 01 44 58 4c 22 b1 dc"),
    (p.sync_read(132, 4, [1, 2]), f"{HDR} fe 09 00 82 84 00 04 00 01 02 ce fa"),
    (
        p.sync_write(116, 4, {1: (150).to_bytes(4, "little"), 2: (170).to_bytes(4, "little")}),
        f"{HDR} fe 11 00 83 74 00 04 00 01 96 00 00 00 02 aa 00 00 00 82 87",
    ),
    (p.bulk_read([(1, 144, 2), (2, 146, 1)]), f"{HDR} fe 0d 00 92 01 90 00 02 00 02 92 00 01 00 1a 05"),
    (
        p.bulk_write([(1, 32, b"\xa0\x00"), (2, 31, b"\x50")]),
        f"{HDR} fe 10 00 93 01 20 00 02 00 a0 00 02 1f 00 01 00 50 b7 68",
    ),
]

STATUS_VECTORS = [
    # (id, error, params, frame)
    (1, 0, h("06 04 26"), f"{HDR} 01 07 00 55 00 06 04 26 65 5d"),
    (1, 0, h("a6 00 00 00"), f"{HDR} 01 08 00 55 00 a6 00 00 00 8c c0"),
    (1, 0, b"", f"{HDR} 01 04 00 55 00 a1 0c"),
    (2, 0, h("1f 08 00 00"), f"{HDR} 02 08 00 55 00 1f 08 00 00 ba be"),
]


@pytest.mark.parametrize(("encoded", "expected"), VECTORS)
def test_instruction_packets_match_robotis_examples(encoded, expected):
    assert encoded == h(expected)
    decoded = p.decode_packet(encoded)
    assert p.encode_instruction(decoded.id, decoded.instruction, decoded.params) == encoded


@pytest.mark.parametrize(("motor_id", "error", "params", "frame"), STATUS_VECTORS)
def test_status_packets_match_robotis_examples(motor_id, error, params, frame):
    assert p.encode_status(motor_id, error, params) == h(frame)
    packet = p.decode_packet(h(frame))
    assert (packet.id, packet.error, packet.params, packet.is_status) == (motor_id, error, params, True)


def test_stuffing_round_trips_and_hides_the_header():
    data = h("ff ff fd 00 ff ff fd")
    frame = p.write(3, 116, data)
    body = frame[7:-2]
    assert p.HEADER not in frame[4:]
    assert body.count(h("ff ff fd fd")) == 2
    assert p.decode_packet(frame).params == (116).to_bytes(2, "little") + data


def test_error_byte_decodes_to_typed_errors_and_alert():
    frame = p.encode_status(5, 0x80 | 6, b"")
    packet = p.decode_packet(frame)
    assert packet.alert
    with pytest.raises(p.DataLimitError) as info:
        packet.raise_for_error()
    assert info.value.motor_id == 5 and info.value.alert
    assert p.status_error(5, 0x80) is None
    assert isinstance(p.status_error(5, 0x7F), p.UnknownStatusError)
    for code, cls in p.STATUS_ERRORS.items():
        assert isinstance(p.status_error(1, code), cls)


def test_decoder_resynchronises_after_garbage_and_a_corrupt_frame():
    good1 = p.encode_status(1, 0, h("a6 00 00 00"))
    good2 = p.encode_status(2, 0, h("1f 08 00 00"))
    corrupt = bytearray(p.encode_status(3, 0, h("01 02 03 04")))
    corrupt[9] ^= 0x40
    stream = h("00 ff 13 ff ff fd") + good1 + bytes(corrupt) + h("fd ff") + good2
    decoder = p.PacketDecoder()
    got = []
    for i in range(0, len(stream), 3):  # arrive in pieces
        got += decoder.feed(stream[i : i + 3])
    assert [(q.id, q.params) for q in got] == [(1, h("a6 00 00 00")), (2, h("1f 08 00 00"))]
    assert any(isinstance(e, p.CrcError) for e in decoder.errors)
    assert decoder.pending == 0


def test_decoder_holds_a_partial_packet_until_discarded():
    frame = p.encode_status(1, 0, b"")
    decoder = p.PacketDecoder()
    assert decoder.feed(frame[:-1]) == []
    assert decoder.pending == len(frame) - 1
    decoder.discard()
    assert decoder.feed(frame) != []


def test_fast_status_round_trip_and_running_crc():
    blocks = [(1, 0, h("01 02 03 04")), (2, 0x80, h("05 06 07 08")), (3, 0, h("ff ff fd 00"))]
    frame = p.encode_fast_status(blocks)
    packet = p.decode_packet(frame)
    assert packet.id == p.BROADCAST_ID
    assert p.parse_fast_status(packet, [4, 4, 4]) == blocks
    # The first block's CRC is the CRC of everything before it.
    first_end = 8 + 2 + 4
    assert int.from_bytes(frame[first_end : first_end + 2], "little") == p.crc16(frame[:first_end])
    with pytest.raises(p.MalformedPacket):
        p.parse_fast_status(packet, [4, 4])


@pytest.mark.parametrize(
    "frame",
    [
        b"",
        h(f"{HDR} 01 02 00 55 00 00"),
        h(f"{HDR} 01 04 00 55 00 a1 0d"),
        h("ff ff ff ff 01 04 00 55 00 a1 0c"),
    ],
)
def test_decode_packet_names_what_is_wrong(frame):
    with pytest.raises(p.DecodeError):
        p.decode_packet(frame)


def test_builders_refuse_bad_arguments():
    with pytest.raises(ValueError, match="motor id 253"):
        p.ping(253)
    with pytest.raises(ValueError, match="3 bytes, expected 4"):
        p.sync_write(116, 4, {1: b"\x00\x00\x00"})
    with pytest.raises(ValueError, match="option"):
        p.factory_reset(1, 0x03)


def test_the_compiled_crc_is_built_and_equals_the_reference():
    """The package's build compiles the CRC (a missing build would silently cost 40 us a packet);
    it agrees with the pure-Python reference on any data and any starting value."""
    import random

    from archimede_driver import _crc

    assert p.crc16 is _crc.crc16
    rng = random.Random(5)
    for n in (0, 1, 2, 7, 64, 255, 1000):
        data = bytes(rng.randrange(256) for _ in range(n))
        start = rng.randrange(65536)
        assert _crc.crc16(data, start) == p.crc16_python(data, start)
        assert _crc.crc16(bytearray(data)) == _crc.crc16(memoryview(data)) == p.crc16_python(data)
