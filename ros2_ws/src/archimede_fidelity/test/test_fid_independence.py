"""The blind proof's generator shares no code with what it tests: its effects are written in its
own modules, which import neither the catalog nor the simulator's extension physics (only the
Extension class, the simulator's public interface for compiled forces), and the independent rig
imports nothing of the simulator at all."""

import ast
from pathlib import Path

import numpy as np

import archimede_fidelity

PACKAGE = Path(archimede_fidelity.__file__).resolve().parent


def _imports(name):
    tree = ast.parse((PACKAGE / name).read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            out |= {f"{node.module}.{a.name}" for a in node.names}
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
    return out


def test_the_generator_imports_no_catalog_and_no_extension_physics():
    used = _imports("generator.py")
    assert not [u for u in used if u.startswith("archimede_fidelity.candidates")]
    assert not [u for u in used if u.startswith("archimede_fidelity.identify")]
    sim_ext = [u for u in used if u.startswith("archimede_sim.model.extensions")]
    assert sim_ext == ["archimede_sim.model.extensions.Extension"]


def test_the_drive_generator_imports_no_catalog_and_no_extension_physics():
    """Its effects are its own: neither the drive catalog, nor the fits, nor the simulator's
    extension physics (only the Extension class, to compile a force of its own)."""
    used = _imports("drive_generator.py")
    tested = ("drive_candidates", "candidates", "identify", "drive_diagnosis")
    assert not [u for u in used if u.startswith(tuple(f"archimede_fidelity.{m}" for m in tested))]
    sim_ext = [u for u in used if u.startswith("archimede_sim.model.extensions")]
    assert sim_ext == ["archimede_sim.model.extensions.Extension"]


def test_the_independent_rig_imports_nothing_of_the_simulator():
    used = _imports("rig.py")
    assert not [u for u in used if u.startswith(("archimede_sim", "archimede_fidelity"))]
    assert "mujoco" in used


def test_the_rig_drops_lands_and_rests_on_its_own_contact():
    """Its nominal drop, against the Kane model's: same start (both from the description), a landing
    and a rest of their own (its contact and spring forms differ: a few mm apart is the point)."""
    from archimede_description import load_rover
    from archimede_fidelity import rig
    from archimede_sim.studies.scenarios import run_drop

    rover = load_rover()
    init = {"G_z": 0.281, "pitch": -0.039, "roll": 0.0042}
    t, ch = rig.drop(rover, init, 0.6)
    kane = run_drop(initial=init, duration=0.6)
    for name in ("Bl_z", "Br_z", "G_z", "pitch", "roll"):
        assert ch[name][0] == kane.channels[name][0] or abs(ch[name][0] - kane.channels[name][0]) < 1e-6
    rest_mj, rest_kane = ch["Bl_z"][-1], kane.channels["Bl_z"][-1]
    assert 0.0 < rest_mj - rest_kane < 0.01  # its stiffer contact stands the rover higher
    assert np.min(ch["Bl_z"]) < rest_mj - 0.005  # it lands and the legs take the impact
    assert np.all(np.abs(ch["roll"][-50:]) < 0.01)


def test_the_rigs_soft_floor_is_a_soil_the_wheels_sink_into():
    """A softer floor must show as one: the rest sinks by millimetres (before the floor outranked the
    tyres' contact defaults and stiffened over a depth, a 'soft floor' sank it by micrometres)."""
    from archimede_description import load_rover
    from archimede_fidelity import rig

    rover = load_rover()
    init = {"G_z": 0.281, "pitch": -0.039, "roll": 0.0042}
    _, hard = rig.drop(rover, init, 0.8)
    _, soft = rig.drop(rover, init, 0.8, "soft_floor", {"soil_width": 0.12, "dampratio": 1.0})
    sink = hard["Bl_z"][-1] - soft["Bl_z"][-1]
    assert 0.003 < sink < 0.03, f"sank {1e3 * sink:.2f} mm"


def test_the_rigs_module_joints_rest_in_lock_without_chattering():
    """The lock spring is stiff and applied explicitly: at too long a step the joints bounce between
    lock and yield at the step rate (their step-to-step change flipping sign at most steps), which
    softens the legs as no hardware does. At rest in lock, a joint's angle must stand still."""
    from archimede_description import load_rover
    from archimede_fidelity import rig

    rover = load_rover()
    init = {"G_z": 0.281, "pitch": -0.039, "roll": 0.0042}
    _, ch = rig.drop(rover, init, 0.8, joints=True)
    rest = ch["beta"][ch["beta"].shape[0] // 2:]
    step = np.diff(rest, axis=0)
    flips = np.mean(np.sign(step[1:]) != np.sign(step[:-1]), axis=0)
    assert np.all(flips < 0.2), f"sign flips per step {np.round(flips, 2)}"
    assert np.all(np.ptp(rest, axis=0) < 1e-5), f"rest spread {np.ptp(rest, axis=0)}"
