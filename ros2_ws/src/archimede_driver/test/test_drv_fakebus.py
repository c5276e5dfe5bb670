"""The fake bus keeps the XM430-W350's control-table rules and timing (in process, no pty)."""

import pytest

from archimede_driver import control_table as ct
from archimede_driver import protocol as p
from archimede_driver.fakebus import FakeBus, wire_time
from archimede_driver.motor_engine import PHYSICS_STEP, FreeShaftEngine
from archimede_driver.motor_model import MotorLimits
from archimede_driver.protocol import HardwareError


def ask(bus, frame, now=None):
    now = bus.now if now is None else now
    return bus.handle(p.decode_packet(frame), now)


def status(bus, frame, now=None):
    replies = ask(bus, frame, now)
    assert len(replies) == 1
    return p.decode_packet(replies[0].data)


def write(bus, motor_id, name, raw, now=None):
    r = ct.reg(name)
    return status(bus, p.write(motor_id, r.address, r.encode(raw)), now)


def read(bus, motor_id, name):
    r = ct.reg(name)
    return r.decode(status(bus, p.read(motor_id, r.address, r.size)).params)


def run_for(bus, seconds):
    end = bus.now + seconds
    while bus.now < end - PHYSICS_STEP:  # advance() moves in whole physics steps
        bus.advance(min(end, bus.now + 0.1))


@pytest.fixture
def bus():
    return FakeBus(range(1, 9), 1_000_000, start_time=0.0)


def test_ping_answers_model_1020_and_broadcast_ping_answers_all_in_id_order(bus):
    packet = status(bus, p.ping(3))
    assert int.from_bytes(packet.params[:2], "little") == ct.table("XM430-W350").model_number == 1020
    replies = ask(bus, p.ping(p.BROADCAST_ID))
    assert [p.decode_packet(r.data).id for r in replies] == list(range(1, 9))
    assert ask(bus, p.ping(42)) == []


def test_eeprom_is_locked_while_torque_is_on(bus):
    assert write(bus, 1, "operating_mode", 1).error == 0
    write(bus, 1, "torque_enable", 1)
    assert write(bus, 1, "operating_mode", 3).error == p.AccessError.code
    assert read(bus, 1, "operating_mode") == 1
    assert write(bus, 1, "present_position", 5).error == p.AccessError.code  # read-only


def test_range_limit_and_length_errors(bus):
    assert write(bus, 2, "operating_mode", 200).error == p.DataRangeError.code
    write(bus, 2, "operating_mode", 1)
    write(bus, 2, "velocity_limit", 100)
    assert write(bus, 2, "goal_velocity", 101).error == p.DataLimitError.code
    assert write(bus, 2, "goal_velocity", -100).error == 0
    r = ct.reg("goal_velocity")
    assert status(bus, p.write(2, r.address, b"\x01\x00")).error == p.DataLengthError.code


def test_position_limits_refuse_goals_in_position_mode(bus):
    write(bus, 3, "min_position_limit", 1000)
    write(bus, 3, "max_position_limit", 3000)
    assert write(bus, 3, "goal_position", 3001).error == p.DataLimitError.code
    assert write(bus, 3, "goal_position", 2999).error == 0


def test_mode_change_resets_profile_and_gains(bus):
    write(bus, 4, "profile_velocity", 50)
    write(bus, 4, "position_p_gain", 1234)
    write(bus, 4, "operating_mode", 1)
    assert read(bus, 4, "profile_velocity") == 0
    assert read(bus, 4, "position_p_gain") == ct.reg("position_p_gain").default


def test_velocity_mode_spins_the_shaft_and_present_registers_follow(bus):
    write(bus, 5, "operating_mode", 1)
    write(bus, 5, "torque_enable", 1)
    write(bus, 5, "goal_velocity", 100)  # 2.4 rad/s
    run_for(bus, 1.5)
    v = ct.reg("present_velocity").to_si(read(bus, 5, "present_velocity"))
    assert v == pytest.approx(100 * ct.reg("goal_velocity").scale, rel=0.05)
    assert read(bus, 5, "present_position") > 2048
    assert read(bus, 5, "moving") == 1
    assert read(bus, 5, "present_input_voltage") == 120


def test_bus_watchdog_stops_the_motor_and_locks_goals_until_cleared(bus):
    write(bus, 6, "operating_mode", 1)
    write(bus, 6, "torque_enable", 1)
    write(bus, 6, "bus_watchdog", 5)  # 100 ms
    write(bus, 6, "goal_velocity", 100)
    run_for(bus, 0.5)  # silence on the bus
    assert read(bus, 6, "bus_watchdog") == -1
    assert write(bus, 6, "goal_velocity", 50).error == p.DataRangeError.code
    run_for(bus, 1.0)
    assert abs(read(bus, 6, "present_velocity")) <= 1
    assert write(bus, 6, "bus_watchdog", -1).error == p.DataRangeError.code  # a state, not a setting
    write(bus, 6, "bus_watchdog", 0)
    assert write(bus, 6, "goal_velocity", 50).error == 0


def test_hardware_error_shuts_down_until_reboot(bus):
    write(bus, 7, "torque_enable", 1)
    bus.raise_hardware_error(7, HardwareError.OVERLOAD)
    assert read(bus, 7, "torque_enable") == 0
    packet = status(bus, p.ping(7))
    assert packet.alert
    assert write(bus, 7, "torque_enable", 1).error == p.ALERT_BIT | p.ResultFail.code
    bus.raise_hardware_error(8, HardwareError.INPUT_VOLTAGE)  # not a shutdown bit by default
    assert status(bus, p.ping(8)).alert and read(bus, 8, "torque_enable") == 0
    status(bus, p.reboot(7))
    assert read(bus, 7, "hardware_error_status") == 0
    assert write(bus, 7, "torque_enable", 1).error == 0


def test_status_return_level_and_broadcast_silence(bus):
    ask(bus, p.write(1, ct.reg("status_return_level").address, b"\x01"))
    r = ct.reg("led")
    assert ask(bus, p.write(1, r.address, b"\x01")) == []
    assert len(ask(bus, p.read(1, r.address, 1))) == 1
    write_led = ct.reg("led")
    assert ask(bus, p.write(p.BROADCAST_ID, write_led.address, b"\x00")) == []


def test_reply_timing_is_return_delay_plus_wire_time(bus):
    frame = p.read(1, 132, 4)
    reply = ask(bus, frame)[0]
    assert reply.after == pytest.approx(250 * 2e-6 + wire_time(15, 1_000_000))
    write(bus, 1, "return_delay_time", 0)
    assert ask(bus, frame)[0].after == pytest.approx(wire_time(15, 1_000_000))
    replies = ask(bus, p.sync_read(132, 4, [1, 2]))
    assert replies[1].after == pytest.approx(wire_time(15, 1e6) + 250 * 2e-6 + wire_time(15, 1e6))


def test_reg_write_waits_for_action(bus):
    r = ct.reg("led")
    status(bus, p.reg_write(2, r.address, b"\x01"))
    assert read(bus, 2, "led") == 0 and read(bus, 2, "registered_instruction") == 1
    assert ask(bus, p.action(p.BROADCAST_ID)) == []
    assert read(bus, 2, "led") == 1
    assert status(bus, p.action(2)).error == p.InstructionError.code


def test_sync_write_fast_sync_read_and_bulk_read(bus):
    r = ct.reg("goal_position")
    ask(bus, p.sync_write(r.address, 4, {1: r.encode(1000), 2: r.encode(3000)}))
    assert (read(bus, 1, "goal_position"), read(bus, 2, "goal_position")) == (1000, 3000)
    fast = ask(bus, p.sync_read(r.address, 4, [1, 2], fast=True))
    blocks = p.parse_fast_status(p.decode_packet(fast[0].data), [4, 4])
    assert [(i, r.decode(d)) for i, _, d in blocks] == [(1, 1000), (2, 3000)]
    bulk = ask(bus, p.bulk_read([(1, r.address, 4), (3, ct.reg("id").address, 1)]))
    assert [p.decode_packet(x.data).params for x in bulk] == [r.encode(1000), b"\x03"]


def test_a_device_at_another_baud_does_not_answer(bus):
    write(bus, 1, "baud_rate", 1)  # 57600: the device now listens at another speed
    assert ask(bus, p.ping(1)) == []
    assert bus.handle(p.decode_packet(p.ping(1)), bus.now, host_baud=57600)


def test_fault_injection_drops_corrupts_and_delays(bus):
    bus.faults.drop(1, motor_id=1)
    assert ask(bus, p.ping(1)) == []
    bus.faults.corrupt(1)
    with pytest.raises(p.DecodeError):
        p.decode_packet(ask(bus, p.ping(2))[0].data)
    bus.faults.delay(0.05)
    normal = ask(bus, p.ping(3))
    assert normal[0].after > 0.05
    assert p.decode_packet(ask(bus, p.ping(3))[0].data).id == 3


def test_factory_reset_keeps_id_when_asked(bus):
    write(bus, 4, "return_delay_time", 0)
    status(bus, p.factory_reset(4, 0x02))
    assert read(bus, 4, "return_delay_time") == 250 and read(bus, 4, "id") == 4


def test_a_loaded_shaft_draws_current_in_proportion_to_the_load(bus):
    write(bus, 5, "operating_mode", 1)
    write(bus, 5, "torque_enable", 1)
    i = [d.motor_id for d in bus.devices].index(5)
    bus.engine.plant.load_torque[i] = -2.0  # N m against the motor
    run_for(bus, 1.5)
    amps = ct.reg("present_current").to_si(read(bus, 5, "present_current"))
    assert amps == pytest.approx(2.0 / bus.limits[i].torque_per_amp, rel=0.1)
    assert abs(read(bus, 5, "present_velocity")) <= 2  # the velocity loop holds zero speed


def test_a_stalled_motor_heats_up_and_shuts_down_on_overheating(bus):
    write(bus, 6, "temperature_limit", 25)  # at ambient: the first heating trips it
    write(bus, 6, "operating_mode", 1)
    write(bus, 6, "torque_enable", 1)
    i = [d.motor_id for d in bus.devices].index(6)
    bus.engine.plant.load_torque[i] = -3.0
    run_for(bus, 1.0)
    assert read(bus, 6, "hardware_error_status") & HardwareError.OVERHEATING
    assert read(bus, 6, "torque_enable") == 0
    assert bus.devices[i].temperature > 25.0
    assert bus.devices[0].temperature == 25.0  # an idle motor stays at ambient


def test_present_position_follows_a_new_homing_offset_at_once(bus):
    before = read(bus, 2, "present_position")
    write(bus, 2, "homing_offset", 100)
    assert read(bus, 2, "present_position") == before + 100


def test_a_simulator_can_stand_in_for_the_free_shafts():
    import numpy as np

    class HeldJoints:
        """A stand-in simulator: holds its joints where they are and records the motor torques."""

        def __init__(self, n):
            self.position = np.full(n, 0.5)
            self.velocity = np.zeros(n)
            self.torques = []

        def step(self, dt, torque):
            self.torques.append(np.array(torque))
            return self.position.copy(), self.velocity.copy()

    sim = HeldJoints(2)
    limits = MotorLimits(no_load_speed=4.8, stall_torque=4.1, stall_current=2.3, supply_voltage=12.0,
                         model="XM430-W350")
    bus = FakeBus([1, 2], 1_000_000, limits, engine=FreeShaftEngine(limits, 2, plant=sim))
    write(bus, 1, "torque_enable", 1)  # position mode, goal 0 ticks far from the held 0.5 rad
    run_for(bus, 0.1)
    assert ct.reg("present_position").to_si(read(bus, 1, "present_position")) == pytest.approx(0.5, abs=0.002)
    torques = np.array(sim.torques)
    assert np.all(torques[:, 1] == 0.0)  # torque off: no push
    assert np.all(torques[-5:, 0] < 0.0)  # pushing back towards the goal, against the held joint


def test_indirect_data_reads_and_writes_the_bytes_its_addresses_name(bus):
    """Indirect Address n names a byte of the table; Indirect Data n reads it (and writes it, with
    that register's own checks), so scattered registers read as one block."""
    position, temperature = ct.reg("present_position"), ct.reg("present_temperature")
    for k in range(4):
        write(bus, 7, f"indirect_address_{k + 1}", position.address + k)
    write(bus, 7, "indirect_address_5", temperature.address)
    run_for(bus, 0.05)
    block = status(bus, p.read(7, ct.reg("indirect_data_1").address, 5)).params
    direct = status(bus, p.read(7, position.address, 4)).params
    assert block[:4] == direct and block[4] == read(bus, 7, "present_temperature")
    # Written through: a goal velocity beyond the limit is refused as a direct write would be.
    write(bus, 7, "operating_mode", 1)
    goal = ct.reg("goal_velocity")
    for k in range(4):
        write(bus, 7, f"indirect_address_{k + 6}", goal.address + k)
    first = ct.reg("indirect_data_6").address
    assert status(bus, p.write(7, first, goal.encode(100))).error == 0
    assert read(bus, 7, "goal_velocity") == 100
    too_fast = read(bus, 7, "velocity_limit") + 1
    assert status(bus, p.write(7, first, goal.encode(too_fast))).error == p.DataLimitError.code
    assert read(bus, 7, "goal_velocity") == 100


def test_a_fast_read_whose_reply_would_not_fit_a_packet_gets_none(bus):
    """Found by the fuzz test: 1024 bytes asked of one motor make a reply longer than a packet may
    be; the devices never start it (and the bus does not fail)."""
    frame = p.encode_instruction(p.BROADCAST_ID, p.Instruction.FAST_SYNC_READ, b"\x00\x00\x00\x04\x01")
    assert ask(bus, frame) == []
    assert ask(bus, p.sync_read(*(ct.reg("present_position").address, 4), [1], fast=True))  # still answers


def test_each_motor_answers_as_its_roles_model():
    """XM540-W270 drive motors: their pings give 1120 and their tables the XM540's factory values and
    ranges (a Current Limit above the XM430's top is accepted), the XM430 steer motors' do not."""
    from archimede_description import load_rover, with_overrides
    from archimede_driver.motor_model import motor_limits

    rover = with_overrides(load_rover(), {"motors.drive.model": "XM540-W270"})
    bus = FakeBus(rover.motors.ids(), 1_000_000, motor_limits(rover))
    steer, drive = rover.motors.wheels["fl"].steer_id, rover.motors.wheels["fl"].drive_id
    models = {}
    for motor_id in (steer, drive):
        models[motor_id] = int.from_bytes(status(bus, p.ping(motor_id)).params[:2], "little")
    assert models == {steer: 1020, drive: 1120}
    assert read(bus, drive, "current_limit") == 2047 and read(bus, steer, "current_limit") == 1193
    assert read(bus, drive, "velocity_limit") == 128 and read(bus, steer, "velocity_limit") == 200
    assert write(bus, drive, "current_limit", 1500).error == 0
    assert write(bus, steer, "current_limit", 1500).error == p.DataRangeError.code
