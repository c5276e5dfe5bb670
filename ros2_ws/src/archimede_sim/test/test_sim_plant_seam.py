"""SimPlant behind a real FakeBus (in process): motor ids, directions, modes, torque off, time."""

import math

import numpy as np
import pytest

from archimede_description import WHEELS, load_rover, with_overrides
from archimede_driver import control_table as ct
from archimede_driver import protocol as p
from archimede_driver import units
from archimede_driver.fakebus import PHYSICS_STEP
from archimede_driver.motor_model import OperatingMode
from archimede_sim.plant import MOTOR_Q, MOTOR_U, OdomFrame, SimPlant, sim_bus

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
    while bus.now < end - PHYSICS_STEP:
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
    return bus.plant.x[MOTOR_U][4:]


@pytest.fixture
def bus():
    return sim_bus(start_time=0.0)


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
    assert bus.plant.torque_mismatches == 0


def test_a_steer_goal_in_position_mode_is_reached_within_one_tick(bus):
    hold_all(bus)
    goal = 0.3  # rad, steer_fr turned left
    m = ROVER.motors.wheels["fr"]
    ticks = units.CENTRE_TICK + round(m.steer_direction * goal / units.RAD_PER_TICK)
    write(bus, m.steer_id, "goal_position", ticks)
    run_for(bus, 1.5)
    steer = bus.plant.x[MOTOR_Q][:4]
    assert steer[WHEELS.index("fr")] == pytest.approx(goal, abs=units.RAD_PER_TICK)
    assert np.all(np.abs(np.delete(steer, WHEELS.index("fr"))) < units.RAD_PER_TICK)


@pytest.mark.parametrize("direction", [1, -1])
def test_the_shaft_convention_is_the_drivers(direction):
    """The driver writes homing = direction * offset and reads joint = direction * (register - centre):
    with an offset steer motor, either way round, the driver must read back the sim's joint angle."""
    rover = with_overrides(ROVER, {"motors.wheels.rl.steer_direction": direction,
                                   "motors.wheels.rl.steer_offset": 0.1})
    m = rover.motors.wheels["rl"]
    plant = SimPlant(range(1, 9), rover=rover, settle=0.0)
    i = plant.ids.index(m.steer_id)
    angle = 0.25
    plant.x[MOTOR_Q][WHEELS.index("rl")] = angle
    plant._sync_shafts()
    homing = round(m.steer_direction * m.steer_offset / units.RAD_PER_TICK)
    register = plant.position[i] / units.RAD_PER_TICK + units.CENTRE_TICK + homing  # as FakeBus computes it
    read_back = m.steer_direction * (round(register) - units.CENTRE_TICK) * units.RAD_PER_TICK
    assert read_back == pytest.approx(angle, abs=units.RAD_PER_TICK)


def test_torque_off_applies_no_torque(bus):
    hold_all(bus)
    run_for(bus, 0.05)
    assert np.all(bus.plant.sim_drive()[1] > 0.0)
    for d in bus.devices:
        write(bus, d.motor_id, "torque_enable", 0)
    run_for(bus, 0.05)
    duty, cap = bus.plant.sim_drive()
    assert np.all(cap == 0.0) and np.all(duty == 0.0)
    assert [bus.plant.model.sim.tau_cap[k] for k in range(8)] == [0.0] * 8


def test_the_bus_runs_its_firmware_loops_every_control_period_and_the_plant_follows_it():
    """Behind the simulator the firmware updates its duty each 1 ms control period, as the offline
    runs do (the default free-shaft plant keeps its coarser step); the plant covers the bus's time."""
    from archimede_driver.fakebus import FakeBus
    from archimede_sim.scenarios import CONTROL_PERIOD

    bus = sim_bus(start_time=0.0, settle=0.0)
    assert bus.physics_step == CONTROL_PERIOD
    assert FakeBus(start_time=0.0).physics_step == PHYSICS_STEP
    run_for(bus, 0.05)
    assert bus.plant.sim_time == pytest.approx(bus.now, abs=1e-9)
    with pytest.raises(ValueError, match="physics_step"):
        FakeBus(start_time=0.0, physics_step=0.0)


def test_step_covers_exactly_dt():
    bus = sim_bus(start_time=0.0, settle=0.0)
    plant = bus.plant
    for dt in (PHYSICS_STEP, 2.5e-3, 0.4e-3):
        before = plant.sim_time
        plant.step(dt, np.zeros(8))
        assert plant.sim_time - before == pytest.approx(dt, abs=1e-12)
        assert plant.ground_truth.time == plant.sim_time


def test_a_plant_slower_than_real_time_skips_steps_and_says_so():
    class SlowClock:
        """Each reading is 3 ms later: every 2 ms step looks like it cost 3 ms of wall time."""

        def __init__(self):
            self.t = 0.0

        def __call__(self):
            self.t += 3e-3
            return self.t

    bus = sim_bus(start_time=0.0, settle=0.0, clock=SlowClock())
    plant = bus.plant
    n = 1000
    for _ in range(n):
        plant.step(PHYSICS_STEP, np.zeros(8))
    assert plant.skipped_s > 0.0
    assert plant.sim_time + plant.skipped_s == pytest.approx(n * PHYSICS_STEP)
    # Skipping keeps the plant's wall time near real time: 1.5 x slow runs about 1 / 1.5 of the steps.
    assert plant.sim_time == pytest.approx(n * PHYSICS_STEP / 1.5, rel=0.1)


def test_bad_ids_and_a_missing_bank_are_clear_errors():
    with pytest.raises(ValueError, match=r"\[99\]"):
        SimPlant([1, 2, 99], settle=0.0)
    plant = SimPlant(range(1, 9), settle=0.0)
    with pytest.raises(RuntimeError, match="attach"):
        plant.step(PHYSICS_STEP, np.zeros(8))


def test_ground_truth_starts_at_the_odom_origin_and_the_accelerometer_reads_gravity(bus):
    hold_all(bus)
    run_for(bus, 0.2)
    frame = OdomFrame(bus.plant)
    run_for(bus, 0.2)
    gt = bus.plant.ground_truth
    pose = frame.base_link(gt)
    assert np.allclose(pose.position, 0.0, atol=1e-3)
    assert np.allclose(pose.quaternion, (0.0, 0.0, 0.0, 1.0), atol=1e-3)
    assert frame.specific_force(gt) == pytest.approx((0.0, 0.0, ROVER.ground.gravity), abs=0.05)


def test_the_motor_slice_is_the_models_steer_then_drive_joints():
    from archimede_description import JOINT_NAMES
    from archimede_sim.derive import COORDINATES

    assert tuple(COORDINATES[MOTOR_Q]) == JOINT_NAMES
