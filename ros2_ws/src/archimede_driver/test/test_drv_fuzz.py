"""Arbitrary bytes never make the codec raise anything but its own typed errors."""

from hypothesis import given, settings
from hypothesis import strategies as st

from archimede_description import load_rover
from archimede_driver import protocol as p
from archimede_driver.fakebus import FakeBus
from archimede_driver.motor_model import MotorLimits

LIMITS = MotorLimits.from_rover(load_rover(), "steer")
ids = st.integers(0, p.MAX_ID)
params = st.binary(max_size=64)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200))
def test_decode_packet_raises_only_decode_errors(data):
    try:
        p.decode_packet(data)
    except p.DecodeError:
        pass


@settings(max_examples=300, deadline=None)
@given(st.lists(st.binary(max_size=40), max_size=8))
def test_stream_decoder_never_raises_on_garbage(chunks):
    decoder = p.PacketDecoder()
    for chunk in chunks:
        for packet in decoder.feed(chunk):
            assert isinstance(packet, p.Packet)


@settings(max_examples=200, deadline=None)
@given(ids, st.integers(0, 0xFF), params, st.binary(max_size=30))
def test_status_round_trips_through_stuffing_after_garbage(motor_id, error, data, garbage):
    frame = p.encode_status(motor_id, error, data)
    decoder = p.PacketDecoder()
    # Garbage ending in a partial header must not hide the packet that follows it.
    got = decoder.feed(garbage + frame)
    assert got and got[-1] == p.Packet(motor_id, p.Instruction.STATUS, data, error)


@settings(max_examples=200, deadline=None)
@given(ids, st.sampled_from(list(p.Instruction)), params)
def test_instruction_round_trips(motor_id, instruction, data):
    if instruction == p.Instruction.STATUS:
        return
    frame = p.encode_instruction(motor_id, instruction, data)
    assert p.decode_packet(frame) == p.Packet(motor_id, instruction, data)


@settings(max_examples=200, deadline=None)
@given(st.binary(min_size=10, max_size=80), st.integers(0, 79), st.integers(1, 255))
def test_a_flipped_byte_is_never_accepted_silently_as_the_original(data, pos, flip):
    frame = bytearray(p.encode_status(1, 0, data))
    pos %= len(frame)
    frame[pos] ^= flip
    try:
        packet = p.decode_packet(bytes(frame))
    except p.DecodeError:
        return
    assert packet != p.Packet(1, p.Instruction.STATUS, data, 0)


@settings(max_examples=300, deadline=None)
@given(
    st.sampled_from([0, 1, 5, 0xFE]),
    st.sampled_from([int(i) for i in p.Instruction] + [0x07, 0x7F]),
    st.binary(max_size=40),
)
def test_the_fake_bus_survives_any_instruction(motor_id, instruction, params):
    bus = FakeBus([1, 5], 1_000_000, limits=LIMITS, start_time=0.0)
    packet = p.Packet(motor_id, instruction, params)
    for reply in bus.handle(packet, 0.01):
        decoded = p.decode_packet(reply.data)  # whatever it answers is a valid packet
        assert decoded.is_status
