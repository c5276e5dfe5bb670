"""SimEngine behind a real FakeBus (in process): motor ids, directions, modes, torque off, time."""

import math

import numpy as np
import pytest

from archimede_description import WHEELS, load_rover, with_overrides
from archimede_driver import control_table as ct
from archimede_driver import protocol as p
from archimede_driver import units
from archimede_driver.motor_link import EngineRunner, MotorLink
from archimede_driver.motor_model import OperatingMode
from archimede_sim.plant.engine import JOINT_NAMES, MOTOR_Q, MOTOR_U, OdomFrame, SimEngine, sim_bus
from archimede_sim.studies.scenarios import CONTROL_PERIOD

ROVER = load_rover()
FULL_DUTY_PWM = round(1.0 / units.DUTY_PER_PWM_UNIT)


def write(bus, motor_id, name, raw):
    r = ct.reg(name)
    replies = bus.handle(p.decode_packet(p.write(motor_id, r.address, r.encode(raw))), bus.now)
    assert p.decode_packet(replies[0].data).error == 0, f"write {name}={raw} to id {motor_id} refused"


def read(bus, motor_id, name):
    r = ct.reg(name)
    replies = bus.handle(p.decode_packet(p.read(motor_id, r.address, r.size)), bus.now)
    return r.decode(p.decode_packet(replies[0].data).params)


def run_for(bus, seconds):
    end = bus.now + seconds
    while bus.now < end - CONTROL_PERIOD:
        bus.advance(min(end, bus.now + 0.1))


def hold_all(bus, rover=ROVER):
    """Every motor on as the driver runs it: steers holding 0 in position mode, drives at rate 0."""
    for w in WHEELS:
        m = rover.motors.wheels[w]
        write(bus, m.steer_id, "operating_mode", int(OperatingMode.POSITION))
        write(bus, m.drive_id, "operating_mode", int(OperatingMode.VELOCITY))
        write(bus, m.steer_id, "goal_position", units.CENTRE_TICK)  # the register's default is 0, i.e. -pi
        for motor_id in (m.steer_id, m.drive_id):
            write(bus, motor_id, "torque_enable", 1)


def wheel_rates(bus):
    return bus.engine.x[MOTOR_U][4:]


@pytest.fixture
def bus():
    return sim_bus()


@pytest.mark.parametrize("wheel", ["fl", "fr"])  # fr's drive is mirrored (direction -1)
def test_one_drive_motors_duty_turns_only_its_wheel_and_with_its_direction(bus, wheel):
    m = ROVER.motors.wheels[wheel]
    hold_all(bus)
    write(bus, m.drive_id, "torque_enable", 0)
    write(bus, m.drive_id, "operating_mode", int(OperatingMode.PWM))
    write(bus, m.drive_id, "torque_enable", 1)
    write(bus, m.drive_id, "goal_pwm", FULL_DUTY_PWM // 3)  # positive motor duty
    run_for(bus, 0.5)
    rates = wheel_rates(bus)
    k = WHEELS.index(wheel)
    assert math.copysign(1.0, rates[k]) == m.drive_direction, f"wheel_{wheel} turned {rates[k]:+.3f} rad/s"
    assert abs(rates[k]) > 0.5
    others = np.delete(rates, k)
    assert np.all(np.abs(others) < 0.05 * abs(rates[k])), f"other wheels turned too: {rates}"
    # The bus reports the shaft the same way round: motor units, the motor's own sense.
    vel = ct.reg("present_velocity").to_si(read(bus, m.drive_id, "present_velocity"))
    assert vel == pytest.approx(m.drive_direction * rates[k], abs=2 * units.RAD_S_PER_VELOCITY_UNIT)


def test_a_steer_goal_in_position_mode_is_reached_within_one_tick(bus):
    hold_all(bus)
    goal = 0.3  # rad, steer_fr turned left
    m = ROVER.motors.wheels["fr"]
    ticks = units.CENTRE_TICK + round(m.steer_direction * goal / units.RAD_PER_TICK)
    write(bus, m.steer_id, "goal_position", ticks)
    run_for(bus, 1.5)
    steer = bus.engine.x[MOTOR_Q][:4]
    assert steer[WHEELS.index("fr")] == pytest.approx(goal, abs=units.RAD_PER_TICK)
    assert np.all(np.abs(np.delete(steer, WHEELS.index("fr"))) < units.RAD_PER_TICK)


@pytest.mark.parametrize("direction", [1, -1])
def test_the_shaft_convention_is_the_drivers(direction):
    """The driver writes homing = direction * offset and reads joint = direction * (register - centre):
    with an offset steer motor, either way round, the driver must read back the sim's joint angle."""
    rover = with_overrides(ROVER, {"motors.wheels.rl.steer_direction": direction,
                                   "motors.wheels.rl.steer_offset": 0.1})
    m = rover.motors.wheels["rl"]
    engine = SimEngine(range(1, 9), rover=rover, settle=0.0)
    i = engine.ids.index(m.steer_id)
    angle = 0.25
    engine.x[MOTOR_Q.start + WHEELS.index("rl")] = angle
    homing = round(m.steer_direction * m.steer_offset / units.RAD_PER_TICK)
    shaft = engine.outputs()["position"][i]
    register = shaft / units.RAD_PER_TICK + units.CENTRE_TICK + homing  # as FakeBus computes it
    read_back = m.steer_direction * (round(register) - units.CENTRE_TICK) * units.RAD_PER_TICK
    assert read_back == pytest.approx(angle, abs=units.RAD_PER_TICK)


def test_torque_off_applies_no_torque(bus):
    hold_all(bus)
    run_for(bus, 0.05)
    caps = bus.engine.model.sim.tau_cap
    assert all(caps[k] > 0.0 for k in range(8))
    for d in bus.devices:
        write(bus, d.motor_id, "torque_enable", 0)
    run_for(bus, 0.05)
    sim = bus.engine.model.sim
    assert [sim.tau_cap[k] for k in range(8)] == [0.0] * 8 and [sim.duty[k] for k in range(8)] == [0.0] * 8


def test_the_firmware_runs_every_control_period_and_the_engine_covers_the_buss_time():
    """Behind the simulator the firmware updates its duty each 1 ms control period, as the offline
    runs do; the engine's clock is the bus's and advances in whole periods only."""
    bus = sim_bus(settle=0.0)
    assert bus.engine.physics_step == CONTROL_PERIOD
    run_for(bus, 0.05)
    assert bus.engine.time == pytest.approx(bus.now, abs=1e-12)
    bus.advance(bus.now + 0.4 * CONTROL_PERIOD)  # less than a period: nothing moves
    assert bus.engine.time == pytest.approx(0.05, abs=CONTROL_PERIOD)
    assert bus.engine.ground_truth.time == bus.engine.time


def test_a_multi_turn_clear_reads_the_shaft_within_one_turn_without_moving_the_joint(bus):
    hold_all(bus)
    m = ROVER.motors.wheels["fl"]
    i = bus.engine.ids.index(m.drive_id)
    bus.engine.x[MOTOR_Q.start + 4] = 7.5  # the wheel has turned more than a revolution
    shaft = bus.engine.outputs()["position"][i]
    assert shaft == pytest.approx(m.drive_direction * 7.5)
    bus.engine.clear_turns(i)
    assert bus.engine.outputs()["position"][i] == pytest.approx(math.remainder(shaft, 2 * math.pi))
    assert bus.engine.x[MOTOR_Q.start + 4] == 7.5


def test_an_engine_slower_than_real_time_falls_behind_and_says_so_without_skipping():
    """A runner whose engine cannot keep up lets the motors' clock fall behind the wall clock:
    every period is simulated (the clock and the state agree), and pacing says by how much."""

    class Clock:
        """Wall time that runs 3 x faster than the engine steps: each reading is 3 ms later."""

        def __init__(self):
            self.t = 0.0

        def __call__(self):
            self.t += 3e-3
            return self.t

    import threading

    engine = SimEngine(range(1, 9), settle=0.0)
    link = MotorLink(8)
    runner = EngineRunner(engine, link, chunk=2 * CONTROL_PERIOD, clock=Clock())
    stop = threading.Event()
    thread = threading.Thread(target=runner.run, args=(stop,))
    thread.start()
    while engine.time < 0.5:
        threading.Event().wait(0.01)
    stop.set()
    thread.join()
    pacing = runner.pacing
    assert pacing.motor_s == pytest.approx(engine.time, abs=1e-9)  # nothing skipped
    assert pacing.lag_s > 0.5 * pacing.wall_s  # and the clock fell behind, counted
    assert pacing.fell_behind_s > 0.0
    assert link.receive()[0] == pytest.approx(engine.time)


def test_bad_ids_and_a_scipy_integrator_are_clear_errors():
    with pytest.raises(ValueError, match=r"\[99\]"):
        SimEngine([1, 2, 99], settle=0.0)
    with pytest.raises(ValueError, match="compiled"):
        SimEngine(range(1, 9), settle=0.0, integrator="rk45")


def test_the_rolling_radius_in_the_description_is_the_models_own():
    """Odometry and wheel commands use the description's rolling radius: it must be what the
    simulated loaded wheel actually rolls (drive straight on flat ground, distance per radian)."""
    from archimede_driver.fakebus import FakeBus

    engine = SimEngine(range(1, 9))
    bus = FakeBus(engine.ids, engine.rover.motors.baudrate, engine=engine)
    hold_all(bus)
    for w in WHEELS:
        m = ROVER.motors.wheels[w]
        write(bus, m.drive_id, "goal_velocity", ct.reg("goal_velocity").from_si(m.drive_direction * 2.0))
    run_for(bus, 1.5)
    x0, turned0 = engine.x[0], engine.x[MOTOR_Q][4:].mean()
    run_for(bus, 1.0)
    rolling = (engine.x[0] - x0) / (engine.x[MOTOR_Q][4:].mean() - turned0)
    assert rolling == pytest.approx(ROVER.geometry.rolling_radius, rel=2e-3)
    assert rolling < ROVER.geometry.wheel_radius


def test_ground_truth_starts_at_the_odom_origin_and_the_accelerometer_reads_gravity(bus):
    hold_all(bus)
    run_for(bus, 0.2)
    frame = OdomFrame(bus.engine)
    run_for(bus, 0.2)
    gt = bus.engine.ground_truth
    pose = frame.base_link(gt)
    assert np.allclose(pose.position, 0.0, atol=1e-3)
    assert np.allclose(pose.quaternion, (0.0, 0.0, 0.0, 1.0), atol=1e-3)
    assert frame.specific_force(gt) == pytest.approx((0.0, 0.0, ROVER.ground.gravity), abs=0.05)


def test_the_motor_slice_is_the_models_steer_then_drive_joints():
    from archimede_description import JOINT_NAMES
    from archimede_sim.model.derive import COORDINATES

    assert tuple(COORDINATES[MOTOR_Q]) == JOINT_NAMES


def test_ground_truth_names_every_joint_of_the_model():
    engine = SimEngine(range(1, 9), settle=0.0)
    gt = engine.ground_truth
    assert len(JOINT_NAMES) == len(gt.joint_position) == len(gt.joint_velocity) == 17
    assert JOINT_NAMES[0] == "phi" and "steer_fl" in JOINT_NAMES and "wheel_rr" in JOINT_NAMES


def test_lockstep_holds_the_engine_to_a_host_that_is_still_talking():
    """With a lead of 30 ms the engine waits for a host that has talked within the last half second
    and not for the last 30 ms of motor time; a host that has gone quiet does not hold it."""
    import threading
    import time

    engine = SimEngine(range(1, 9), settle=0.0)
    link = MotorLink(8)
    runner = EngineRunner(engine, link, chunk=2 * CONTROL_PERIOD, lockstep=0.03)
    link.host_contact(0.0)  # the host spoke at motor time 0, just now
    stop = threading.Event()
    thread = threading.Thread(target=runner.run, args=(stop,))
    thread.start()
    time.sleep(0.3)
    held_at = engine.time
    assert held_at <= 0.03 + 1e-9 and runner.pacing.held_s > 0.0  # waited for the host
    link.host_contact(held_at)  # the host comes back: the engine moves on by the lead again
    time.sleep(0.2)
    assert held_at < engine.time <= held_at + 0.03 + 1e-9
    time.sleep(1.0)  # silent for longer than FREE_RUN_AFTER_S: free-running again
    assert engine.time > held_at + 0.1
    stop.set()
    thread.join()
