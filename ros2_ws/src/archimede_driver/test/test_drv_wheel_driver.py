"""The wheel driver against the fake bus over a real pseudo-terminal: setup, cycle, faults."""

import time

import pytest

from archimede_description import load_rover, with_overrides
from archimede_driver import control_table as ct
from archimede_driver.client import DEFAULT_MARGIN
from archimede_driver.fakebus import FakeBus
from archimede_driver.fakebus_server import FakeBusServer
from archimede_driver.protocol import HardwareError
from archimede_driver.wheel_driver import CommandError, DriverConfig, WheelDriver

ROVER = load_rover()
MARGIN = DEFAULT_MARGIN  # as shipped: the bus's replies are on time, lateness is a fault we inject
STEER = [0.3, -0.2, 0.1, -0.4]
RATES = [2.0, 2.0, 2.0, 2.0]


@pytest.fixture
def bench(tmp_path):
    bus = FakeBus(range(1, 9), ROVER.motors.baudrate)
    with FakeBusServer(bus, link=tmp_path / "opencr") as server:
        driver = WheelDriver(
            ROVER, DriverConfig(port=server.path, baudrate=ROVER.motors.baudrate, margin=MARGIN)
        )
        yield driver, server, bus
        driver.shutdown()


@pytest.fixture
def bus_bound(fakebus_link):
    """A driver asked for more cycles a second than the wire carries (1000 Hz: about 290 fit)."""
    driver = WheelDriver(ROVER, DriverConfig(port=str(fakebus_link), baudrate=ROVER.motors.baudrate,
                                             margin=MARGIN, rate_hz=1000))
    yield driver
    driver.shutdown()


def cycle(driver, seconds, command=True, period=0.01, until=None, steer=STEER, rates=RATES):
    """Driver cycles for `seconds`, commanding `steer` and `rates` each cycle (unless not
    `command`); the last sample, or the first for which `until(sample)` holds (a bound on
    recovery, not a timing test: one late cycle on a loaded machine is not a fault)."""
    sample, end = None, time.monotonic() + seconds
    while time.monotonic() < end:
        now = time.monotonic()
        if command:
            driver.set_command(steer, rates, now)
        sample = driver.step(now) or sample
        if until is not None and sample is not None and until(sample):
            break
        time.sleep(max(0.0, period - (time.monotonic() - now)))
    return sample


def reached(sample, steer=STEER, rates=RATES):
    """A fresh reading of the steering where it was sent and the wheels at their rates: what
    cycle(..., until=) waits for, since on a loaded machine the motors' clock falls behind and the
    driver's first cycles take longer (a sample whose reads timed out still holds the old values)."""
    return (all(sample.fresh) and sample.position[:4] == pytest.approx(steer, abs=0.02)
            and sample.velocity[4:] == pytest.approx(rates, rel=0.05, abs=0.05))


def reg(bus, motor_id, name):
    dev = next(d for d in bus.devices if d.motor_id == motor_id)
    return dev.get(name)


def test_configuration_follows_the_description(bench):
    driver, _, bus = bench
    assert driver.step(time.monotonic()) is not None
    for w in ROVER.motors.wheels.values():
        assert reg(bus, w.steer_id, "operating_mode") == 3
        assert reg(bus, w.drive_id, "operating_mode") == 1
        for i in (w.steer_id, w.drive_id):
            assert reg(bus, i, "return_delay_time") == 0
            assert reg(bus, i, "torque_enable") == 1
            assert reg(bus, i, "bus_watchdog") == driver.config.watchdog_units
    fl = ROVER.steering.limits["fl"]
    pos = ct.reg("max_position_limit")
    steer_fl = ROVER.motors.wheels["fl"].steer_id
    assert pos.to_si(reg(bus, steer_fl, "max_position_limit")) == pytest.approx(fl.upper, abs=pos.scale)
    assert pos.to_si(reg(bus, steer_fl, "min_position_limit")) == pytest.approx(fl.lower, abs=pos.scale)


def test_commands_move_the_joints_and_the_right_side_is_mirrored(bench):
    driver, _, bus = bench
    sample = cycle(driver, 5.0, until=reached)
    assert sample.names == tuple(driver.joints[k].name for k in range(8))
    assert sample.position[:4] == pytest.approx(STEER, abs=0.02)
    assert sample.velocity[4:] == pytest.approx(RATES, rel=0.05)
    for w in ("fr", "rr"):  # mirrored: the motor turns backwards for a forward wheel
        assert reg(bus, ROVER.motors.wheels[w].drive_id, "present_velocity") < 0
    assert reg(bus, ROVER.motors.wheels["fl"].drive_id, "present_velocity") > 0


def test_bad_commands_are_refused_whole(bench):
    driver, _, _ = bench
    with pytest.raises(CommandError, match="steer_fl"):
        driver.set_command([3.0, 0, 0, 0], [0, 0, 0, 0], 0.0)
    with pytest.raises(CommandError, match="wheel_rr"):
        driver.set_command([0, 0, 0, 0], [0, 0, 0, 99.0], 0.0)
    with pytest.raises(CommandError):
        driver.set_command([float("nan"), 0, 0, 0], [0, 0, 0, 0], 0.0)
    with pytest.raises(CommandError):
        driver.set_command([0, 0, 0], [0, 0, 0, 0], 0.0)


def test_corrupt_missing_and_late_replies_are_counted_not_fatal(bench):
    driver, _, bus = bench
    cycle(driver, 0.1)
    bus.faults.corrupt(3)
    bus.faults.drop(3)  # the cycle's one Fast Sync Read reply carries every motor
    bus.faults.delay(2 * MARGIN, 2)
    end = time.monotonic() + 20
    while bus.faults.pending and time.monotonic() < end:
        cycle(driver, 0.05)
    assert bus.faults.pending == 0
    complete = [all(cycle(driver, 0.03).fresh) for _ in range(10)]
    status = driver.status()
    assert status.connected
    assert status.corrupt_packets >= 1
    assert sum(status.timeouts.values()) >= 3
    assert sum(complete) >= 8, complete  # recovered once the faults were spent


def test_a_reply_too_late_for_its_request_is_never_taken_for_the_next_ones(bench):
    """A state reply that arrives after its request timed out is thrown away (the client waits it
    out once), and a reading whose Realtime Tick has not moved is not published as fresh."""
    driver, _, bus = bench
    cycle(driver, 0.2)
    # The next reply (the next cycle's state read), later than the client will wait but within the
    # one margin it then waits the reply out: half a margin past its deadline (the margin it has
    # learnt, which a loaded machine stretches beyond the shipped floor). On a loaded machine the
    # fake's own thread can send it later still, past the wait-out (then the input flush before the
    # next request throws it away, uncounted), or the margin grows before the read: the set-up is
    # tried again, at most three times; every try must leave the next reading fresh.
    landed = []
    for _ in range(3):
        before = driver.client.late_replies
        bus.faults.delay(1.5 * driver.client.latency.margin, 1)
        driver.set_command(STEER, RATES, time.monotonic())
        late = driver.step(time.monotonic())
        after = driver.step(time.monotonic())  # waits the late one out first, then reads afresh
        assert all(after.fresh)
        landed.append((not any(late.fresh), driver.client.late_replies - before))
        if landed[-1] == (True, 1):  # not taken in time, counted when it came
            break
    assert landed[-1] == (True, 1), landed
    # The same reply twice is one reading: replayed with its Realtime Tick unmoved, it is stale.
    replies = []
    real = driver.client.finish_sync_read

    def replay(again=False):
        replies.append(real(again=again))  # the line's own reply is taken, the first one handed on
        return replies[0]

    driver.client.finish_sync_read = replay
    time.sleep(0.02)  # a control period: the motors' clocks move on before the first reading
    first = driver.step(time.monotonic())
    second = driver.step(time.monotonic())
    driver.client.finish_sync_read = real
    assert all(first.fresh) and not any(second.fresh)
    assert driver.status().health["wheel_fl"].stale_reads >= 1


def test_unplugged_port_is_reported_then_reinitialised(bench):
    driver, server, bus = bench
    cycle(driver, 0.1)
    server.unplug()
    cycle(driver, 0.3)
    assert not driver.connected
    assert "port" in driver.status().message
    assert reg(bus, ROVER.motors.wheels["fl"].drive_id, "bus_watchdog") == -1  # the host went quiet
    # A power cycle meanwhile loses a motor's RAM: the driver must set it up again.
    bus.devices[0].reboot()
    server.replug()
    # A bound on getting back: the next attempt is up to a backoff away, then the set-up itself.
    sample = cycle(driver, 5.0, until=lambda s: driver.connected and all(s.fresh))
    assert driver.connected and all(sample.fresh)
    assert driver.status().reconnect_attempts >= 2
    assert reg(bus, ROVER.motors.wheels["fl"].steer_id, "torque_enable") == 1


def test_hardware_error_reboot_policy_restores_the_motor(bench):
    driver, _, bus = bench
    cycle(driver, 0.1)
    drive_fl = ROVER.motors.wheels["fl"].drive_id
    bus.raise_hardware_error(drive_fl, HardwareError.OVERLOAD)
    cycle(driver, 0.3)
    health = driver.status().health["wheel_fl"]
    assert health.reboots == 1 and not health.safe
    assert reg(bus, drive_fl, "torque_enable") == 1
    assert reg(bus, drive_fl, "operating_mode") == 1


def test_hardware_error_safe_policy_keeps_torque_off(tmp_path):
    bus = FakeBus(range(1, 9), ROVER.motors.baudrate)
    with FakeBusServer(bus) as server:
        driver = WheelDriver(
            ROVER, DriverConfig(port=server.path, hardware_error_policy="safe", margin=MARGIN)
        )
        cycle(driver, 0.1)
        steer_rr = ROVER.motors.wheels["rr"].steer_id
        bus.raise_hardware_error(steer_rr, HardwareError.OVERHEATING)
        samples = [cycle(driver, 0.03) for _ in range(10)]
        assert driver.status().health["steer_rr"].safe
        assert reg(bus, steer_rr, "torque_enable") == 0
        assert sum(s.fresh[3] for s in samples) >= 5  # still read and reported
        driver.shutdown()


def test_watchdog_stops_the_motors_when_the_host_goes_quiet_and_is_rearmed(bench):
    driver, _, bus = bench
    cycle(driver, 0.5)
    time.sleep(0.4)  # the host "dies": no more packets
    # nobody steps the bus: its own clockwork trips the watchdog, as the motor's firmware does
    drive = ROVER.motors.wheels["fl"].drive_id
    assert reg(bus, drive, "bus_watchdog") == -1
    assert reg(bus, drive, "goal_velocity") == 0
    # The host comes back: the driver sees the trip, re-arms the watchdog, and the wheels go again.
    sample = cycle(driver, 5.0, until=reached)
    assert driver.status().watchdog_trips >= 1
    assert reg(bus, drive, "bus_watchdog") == driver.config.watchdog_units
    assert sample.velocity[4:] == pytest.approx(RATES, rel=0.05)


def test_shutdown_turns_torque_off(bench):
    driver, _, bus = bench
    cycle(driver, 0.1)
    driver.shutdown()
    assert all(d.get("torque_enable") == 0 for d in bus.devices)


def test_no_port_at_all_is_reported_with_backoff(tmp_path):
    driver = WheelDriver(ROVER, DriverConfig(port=str(tmp_path / "absent")))
    assert driver.step(0.0) is None and driver.step(0.01) is None
    assert driver.status().reconnect_attempts == 1  # the second call waited out the backoff
    assert "absent" in driver.status().message


def test_noise_on_the_line_never_crashes_the_driver(bench):
    import random
    import threading

    driver, server, _ = bench
    cycle(driver, 0.1)
    rng = random.Random(4)
    stop = threading.Event()
    pieces = [
        b"\xff\xff\xfd\x00",
        b"\xff\xff\xfd\x00\x01\xff\xff",
        b"\xff\xff\xfd\x00\xfe\x05\x00\x55",
        b"\xfd\xfd",
    ]

    def noise():
        while not stop.is_set():
            chunk = rng.choice(pieces) + rng.randbytes(rng.randrange(0, 12))
            server.inject(chunk)
            time.sleep(0.002)

    thread = threading.Thread(target=noise, daemon=True)
    thread.start()
    try:
        fresh = 0
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            sample = driver.step(time.monotonic())
            fresh += sample is not None and all(sample.fresh)
            time.sleep(0.005)
    finally:
        stop.set()
        thread.join()
    assert driver.client is not None and driver.client.decoder.skipped_bytes > 0
    assert fresh > 0
    recovered = cycle(driver, 3.0, until=lambda s: all(s.fresh))
    assert all(recovered.fresh)  # and it is all forgotten once the line is clean


def test_steer_direction_and_offset_map_joint_to_motor(tmp_path):
    from archimede_description import with_overrides

    rover = with_overrides(
        ROVER, {"motors.wheels.fr.steer_direction": -1, "motors.wheels.fr.steer_offset": 0.1}
    )
    bus = FakeBus(range(1, 9), rover.motors.baudrate)
    with FakeBusServer(bus) as server:
        driver = WheelDriver(rover, DriverConfig(port=server.path, margin=MARGIN))
        first = driver.step(time.monotonic())
        assert first.position[1] == pytest.approx(0.1, abs=0.002)  # shaft at centre = the offset
        sample = cycle(driver, 5.0, steer=[0.0, 0.4, 0.0, 0.0], rates=[0.0] * 4,
                       until=lambda s: s.fresh[1] and abs(s.position[1] - 0.4) < 0.005)
        i = [d.motor_id for d in bus.devices].index(rover.motors.wheels["fr"].steer_id)
        # Motor angle = direction * (joint - offset) = -(0.4 - 0.1).
        assert bus.link.receive()[1]["position"][i] == pytest.approx(-0.3, abs=0.01)
        assert sample.position[1] == pytest.approx(0.4, abs=0.01)
        lo, hi = (
            ct.reg(n).to_si(reg(bus, rover.motors.wheels["fr"].steer_id, n))
            for n in ("min_position_limit", "max_position_limit")
        )
        fr = rover.steering.limits["fr"]
        # Limits are in the homed frame (present = raw + homing offset): -(joint limits), swapped.
        assert (lo, hi) == pytest.approx((-fr.upper, -fr.lower), abs=2 * ct.reg("goal_position").scale)
        driver.shutdown()


def test_a_missing_motor_is_reported_the_others_run_and_it_joins_when_it_appears():
    bus = FakeBus(range(1, 9), ROVER.motors.baudrate)
    late = next(d for d in bus.devices if d.motor_id == ROVER.motors.wheels["rl"].drive_id)
    late._set("baud_rate", ct.baud_code(57600))  # deaf to this bus, as if unpowered
    with FakeBusServer(bus) as server:
        driver = WheelDriver(ROVER, DriverConfig(port=server.path, margin=MARGIN))
        # the others read fresh, on a loaded machine too (a cycle whose read came late is not stale)
        others = [True] * 6 + [False, True]
        sample = cycle(driver, 5.0, until=lambda s: s.fresh == others)
        health = driver.status().health
        assert not health["wheel_rl"].responding and "ping" in health["wheel_rl"].problem
        assert "wheel_rl" in driver.status().message
        assert sample.fresh == others
        late._set("baud_rate", ct.baud_code(ROVER.motors.baudrate))
        end = time.monotonic() + 5
        while not all(sample.fresh) and time.monotonic() < end:
            sample = cycle(driver, 0.2)
        assert all(sample.fresh)
        assert late.get("operating_mode") == 1 and late.get("torque_enable") == 1
        driver.shutdown()


def test_the_first_scan_asks_silent_motors_again_at_once():
    """Replies a busy host lost are not missing motors: the scan asks again within the configuration,
    so all eight run from the first cycle (not after rescans spread over seconds)."""
    bus = FakeBus(range(1, 9), ROVER.motors.baudrate)
    for motor_id in (2, 5, 7):
        bus.faults.drop(2, motor_id=motor_id)  # their first two pings go unanswered
    with FakeBusServer(bus) as server:
        driver = WheelDriver(ROVER, DriverConfig(port=server.path, margin=MARGIN))
        driver.set_command(STEER, RATES, time.monotonic())
        sample = driver.step(time.monotonic())
        assert sample is not None and bus.faults.pending == 0
        assert all(h.responding for h in driver.status().health.values()), driver.message
        driver.shutdown()


def test_a_motor_of_another_model_than_the_description_says_is_not_configured(tmp_path):
    """The bus has an XM540-W270 where the description has the fl drive an XM430-W350: that motor is
    left alone (torque off, factory mode) and its health says which model answered; the others run."""
    from archimede_driver.motor_model import motor_limits

    limits = list(motor_limits(ROVER, range(1, 9)))
    odd = ROVER.motors.wheels["fl"].drive_id
    xm540 = motor_limits(with_overrides(ROVER, {"motors.drive.model": "XM540-W270"}), [odd])[0]
    limits[odd - 1] = xm540
    bus = FakeBus(range(1, 9), ROVER.motors.baudrate, tuple(limits))
    with FakeBusServer(bus, link=tmp_path / "opencr") as server:
        config = DriverConfig(port=server.path, baudrate=ROVER.motors.baudrate, margin=MARGIN)
        driver = WheelDriver(ROVER, config)
        try:
            cycle(driver, 0.3)
            health = driver.health["wheel_fl"]
            assert not health.responding
            assert "XM540-W270 (model number 1120)" in health.problem and "XM430-W350" in health.problem
            assert reg(bus, odd, "torque_enable") == 0 and reg(bus, odd, "operating_mode") == 3
            for w in ROVER.motors.wheels.values():
                for i in {w.steer_id, w.drive_id} - {odd}:
                    assert reg(bus, i, "torque_enable") == 1
        finally:
            driver.shutdown()


def test_the_shipped_rate_sends_one_request_at_a_time(bench):
    driver, _, _ = bench
    cycle(driver, 0.1)
    assert not driver.client.reading  # 100 Hz leaves the wire idle between cycles: nothing in flight


def test_bus_bound_the_next_read_is_on_the_wire_while_a_reply_is_decoded(bus_bound):
    driver = bus_bound
    sample = cycle(driver, 5.0, period=0.0, until=reached)
    assert driver.client.reading  # the next cycle's request left before step() returned
    assert sample.position[:4] == pytest.approx(STEER, abs=0.02)
    assert sample.velocity[4:] == pytest.approx(RATES, rel=0.05)
    # The goals still follow the commands (one cycle later): a stop stops the wheels.
    stop = [0.0] * 4
    sample = cycle(driver, 5.0, period=0.0, rates=stop, until=lambda s: reached(s, rates=stop))
    assert sample.velocity[4:] == pytest.approx([0.0] * 4, abs=0.05)
    assert driver.status().corrupt_packets == 0  # no reply taken for another's


def test_another_transaction_while_a_read_is_in_flight_loses_nothing(bus_bound):
    """A rescan or a health read needs the line while the cycle's read is out: its replies are taken
    first and kept for the cycle, and neither is mistaken for the other (each would be counted a
    timeout or a corrupt packet, and a stale reading would not be where the steering is)."""
    driver = bus_bound
    cycle(driver, 5.0, period=0.0, until=reached)
    assert driver.client.reading
    before = driver.status()
    steer_fl = ROVER.motors.wheels["fl"].steer_id
    temperature = ct.reg("present_temperature")
    raw = driver.client.read(steer_fl, temperature.address, temperature.size)
    assert 10 <= raw[0] <= 80  # degC: the temperature, not a piece of the state block
    sample = driver.step(time.monotonic())  # the reply that was in flight, kept
    assert sample.position[:4] == pytest.approx(STEER, abs=0.02)
    status = driver.status()
    assert status.corrupt_packets == before.corrupt_packets
    assert sum(status.timeouts.values()) == sum(before.timeouts.values())
    assert status.late_replies == before.late_replies
