"""The drive catalog: what a driving rover may have that the model lacks, or numbers it may have
wrong, each with its physical meaning and the range a fit may vary it over.

The drop catalog's two kinds (candidates.Candidate): an EXTENSION adds physics (rolling
resistance, actuation latency), a DESCRIPTION candidate re-tunes numbers the model has:
  wheel_radius        the wheels' effective rolling radius (geometry.wheel_radius): a worn or
                      lugged tyre covers another distance per radian; odometry (the stack's
                      rolling radius) does not know it, ground truth does;
  ground_friction     the friction law's level (mu_s and mu_k together): how much the wheels can
                      push before they slip, and what in-place turns cost the motors (scrubbing);
  soil_shear          the friction law's slip scale (v_s and v_k together), read as soft soil's
                      Janosi-Hanamoto shear: tau = tau_max (1 - exp(-j / K)), traction building up
                      over a shear displacement j the shear modulus K sets, so at a slip velocity
                      of about K v / L (contact length L) instead of the millimetres per second of a
                      hard floor: more slip under load;
  soil_sinkage        the ground's normal law (k_g and its exponent sigma), read as Bekker's
                      pressure-sinkage p = k z^n: a rigid wheel's load on such soil grows as
                      z^(n + 1/2), so sigma = n + 1/2 and k_g the soil's modulus times the wheel's
                      width and root diameter (Bekker): it sinks further and stands lower;
  rolling_resistance  a torque opposing each wheel's rotation, c_rr of its load (extension);
  motor_torque        the motors' stall torque scaled (a current limit, a weak battery): climbs and
                      starts where they saturate lag behind the commands (every motor: the
                      description has one motor model for steering and drive);
  motor_speed         their no-load speed scaled (a lower supply voltage): the top speed they reach;
  latency             actuation latency: the goal registers act later than the bus delivered them
                      (archimede_sim.plant.fitted.LATENCY: a pseudo-override the engine seam carries).
Ranges cover what is physically plausible on a rover of this size. Each builds an
archimede_sim.model.extensions.Variant from the rover description it is given (the recording's).
"""

from __future__ import annotations

from archimede_fidelity.candidates import CANDIDATES as DROP_CATALOG
from archimede_fidelity.candidates import Candidate, Parameter, scaled
from archimede_sim.model import extensions as ext
from archimede_sim.model.extensions import Variant
from archimede_sim.plant.fitted import LATENCY

P = Parameter


def rover_weight(rover) -> float:
    """The whole rover's weight [N]: chassis, two bogies, four legs of two modules and a wheel."""
    legs = rover.modules.module_1.mass + rover.modules.module_2.mass + rover.wheel.mass
    return (rover.chassis.mass + 2 * rover.bogie.mass + 4 * legs) * rover.ground.gravity


def _sinkage(rover, v):
    return Variant(
        overrides={
            "ground.stiffness": rover.ground.stiffness * v["stiffness_scale"],
            "ground.exponent": v["exponent"],
        }
    )


def _rolling(rover, v):
    e = ext.rolling_resistance(load=rover_weight(rover) / 4.0, radius=rover.geometry.wheel_radius)
    return Variant(
        (e,),
        {
            "rolling_resistance.coefficient": v["coefficient"],
            "rolling_resistance.load": rover_weight(rover) / 4.0,
            "rolling_resistance.radius": rover.geometry.wheel_radius,
        },
    )


def _torque(rover, v):
    return Variant(overrides={rover.motors.override_key("drive", "stall_torque"):
                    rover.motors.model("drive").stall_torque * v["scale"]})


def _speed(rover, v):
    return Variant(overrides={rover.motors.override_key("drive", "no_load_speed"):
                    rover.motors.model("drive").no_load_speed * v["scale"]})


DRIVE_CANDIDATES: dict[str, Candidate] = {
    c.name: c
    for c in (
        Candidate(
            "wheel_radius",
            "description",
            "the wheels' effective rolling radius re-tuned (geometry.wheel_radius): another distance "
            "covered per radian of wheel turn, which the odometry's rolling radius does not know",
            (P("scale", 0.9, 1.1, (0.96, 1.04), unit="1"),),
            # the plant's wheels scaled, its loaded rolling radius with them (as the description
            # requires); the stack's odometry keeps the description's
            scaled(("geometry.wheel_radius", "scale"), ("geometry.rolling_radius", "scale")),
        ),
        DROP_CATALOG["ground_friction"],
        Candidate(
            "soil_shear",
            "description",
            "the friction law's slip scale re-tuned (v_s, v_k), soft soil's Janosi-Hanamoto shear: "
            "traction builds up only over a larger slip, so loaded wheels slip more",
            (P("scale", 1.0, 1000.0, (10.0, 100.0), log=True, unit="1"),),
            scaled(("friction.v_static", "scale"), ("friction.v_kinetic", "scale")),
        ),
        Candidate(
            "soil_sinkage",
            "description",
            "the ground's normal law re-tuned (k_g, sigma), Bekker's pressure-sinkage on soft soil: "
            "sigma = n + 1/2, the wheels sink further and the rover stands lower",
            (
                P("stiffness_scale", 0.001, 1.0, (0.01, 0.1), log=True, unit="1"),
                P("exponent", 1.0, 2.2, (1.5,), unit="1"),
            ),
            _sinkage,
        ),
        Candidate(
            "rolling_resistance",
            "extension",
            "rolling resistance at each wheel, c_rr of its share of the rover's weight, against its "
            "rotation: the drive motors work harder at speed, a coasting wheel slows",
            (P("coefficient", 0.0, 0.3, (0.03, 0.1), unit="1"),),
            _rolling,
        ),
        Candidate(
            "motor_torque",
            "description",
            "the motors' stall torque scaled (a current limit, a weak battery): where they saturate, "
            "the wheels fall behind the commands",
            (P("scale", 0.01, 1.2, (0.03, 0.1, 0.4), log=True, unit="1"),),
            _torque,
        ),
        Candidate(
            "motor_speed",
            "description",
            "the motors' no-load speed scaled (a lower supply voltage): the speed they top out at",
            (P("scale", 0.3, 1.2, (0.5, 0.8), unit="1"),),
            _speed,
        ),
        Candidate(
            "latency",
            "extension",
            "actuation latency: the motors act on the goals later than the bus delivered them "
            "(transport, a busy host, the firmware's own delay)",
            (P("latency", 0.0, 0.3, (0.03, 0.08, 0.15), unit="s"),),
            lambda r, v: Variant(overrides={LATENCY: v["latency"]}),
        ),
    )
}


def select_drive(names: list[str] | None) -> list[Candidate]:
    """The named drive candidates (all when None); an unknown name fails naming it and the known ones."""
    if not names:
        return list(DRIVE_CANDIDATES.values())
    unknown = [n for n in names if n not in DRIVE_CANDIDATES]
    if unknown:
        raise KeyError(f"unknown drive candidate {unknown[0]!r}; known: {', '.join(DRIVE_CANDIDATES)}")
    return [DRIVE_CANDIDATES[n] for n in names]
