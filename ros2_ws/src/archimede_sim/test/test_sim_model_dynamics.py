"""Physics checks of the compiled model: energy, static rest, symmetry, mass matrix properties."""

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import minimize

from archimede_description import WHEELS, load_rover, with_overrides
from archimede_sim.model.integrators import Stepper
from archimede_sim.model.runtime import NDOF, NX, Model
from archimede_sim.studies.scenarios import drop_state, simulate
from archimede_sim.studies.terrain import Terrain


@pytest.fixture(scope="module")
def rover():
    return load_rover()


def _body_masses(rover):
    """Masses in the derivation's body order: chassis, left bogie and its legs (fl, rl), right (fr, rr)."""
    leg = [rover.modules.module_1.mass, rover.modules.module_2.mass, rover.wheel.mass] * 2
    return np.array([rover.chassis.mass, rover.bogie.mass, *leg, rover.bogie.mass, *leg])


def _spring_energy(rover, beta):
    ss = rover.s_structure
    m0 = np.array([getattr(ss.preload[w], t).m0 for w in WHEELS for t in ("tau_1", "tau_2")])
    f = ss.sharpness
    preload = 2 * m0 / np.pi * (beta * np.arctan(f * beta) - np.log1p((f * beta) ** 2) / (2 * f))
    return float(np.sum(preload + 0.5 * ss.stiffness * beta**2))


def _contact_energy(model, rover, x):
    """Ground potential of the four wheels on flat ground at z = 0 (see _centroid_contact_energy)."""
    wk = model.wheel_kinematics(x)
    total = 0.0
    for w in range(4):
        frame = wk[w, 3:12].reshape(3, 3)
        reach = rover.geometry.wheel_radius * np.hypot(frame[2, 1], frame[2, 2])  # lowest rim point
        total += _centroid_contact_energy(rover, reach - wk[w, 2])
    return total


def _energy(model, rover, x, contact=False):
    """Kinetic energy from M, potential from the bodies' heights and the springs' own integrals."""
    M, _ = model.mass_and_force(x)
    u = x[NDOF:]
    heights = model.mass_centres(x)[:, 2]
    e = 0.5 * u @ M @ u + rover.ground.gravity * _body_masses(rover) @ heights
    e += _spring_energy(rover, x[7:15])
    return e + (_contact_energy(model, rover, x) if contact else 0.0)


def test_free_flight_conserves_energy_with_springs_and_no_damping(rover):
    model = Model(rover, Terrain.flat(-10.0, half_size=1.0), joint_damping=np.zeros(8))
    rng = np.random.default_rng(7)
    x = np.zeros(NX)
    x[2] = 1.0
    x[3:7] = rng.normal(0.0, 0.3, 4)
    x[7:23] = rng.normal(0.0, 0.1, 16)
    x[NDOF:] = rng.normal(0.0, 1.0, NDOF)
    e0 = _energy(model, rover, x)
    stepper = Stepper(model, "dopri5", 1e-10, 1e-12)
    for k in range(150):
        stepper.advance(x, k * 1e-3, (k + 1) * 1e-3)
    assert abs(_energy(model, rover, x) - e0) < 1e-6 * abs(e0)


def test_undamped_frictionless_bounce_keeps_its_energy(rover):
    """Contact without damping is elastic: after landing and rebounding, energy is (nearly) kept."""
    soft = with_overrides(rover, {"ground.damping": 0.0})
    model = Model(soft, Terrain.flat(0.0, half_size=2.0), joint_damping=np.zeros(8))
    x = np.zeros(NX)
    x[2] = 0.24
    e0 = _energy(model, soft, x, contact=True)
    stepper = Stepper(model, "dopri5", 1e-9, 1e-11)
    saw_contact = False
    for k in range(120):
        stepper.advance(x, k * 1e-3, (k + 1) * 1e-3)
        saw_contact |= model.sim.n_contacts > 0
    assert saw_contact
    # The centroid contact law is conservative only for wheels that do not tilt; allow 0.5 %.
    assert abs(_energy(model, soft, x, contact=True) - e0) < 5e-3 * abs(e0)


def test_mass_matrix_is_symmetric_positive_definite_at_random_states(rover):
    model = Model(rover, Terrain.flat(-10.0, half_size=1.0))
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rng.normal(0.0, 0.5, NX)
        M, _ = model.mass_and_force(x)
        assert np.allclose(M, M.T, atol=0.0)
        assert np.linalg.eigvalsh(M).min() > 0.0
        # Translational block: the total mass on the diagonal, whatever the pose.
        total = _body_masses(rover).sum()
        assert np.allclose(np.diag(M)[:3], total, rtol=1e-12)


def test_contact_sees_the_wheel_kinematics_of_the_state_it_is_evaluated_at(rover):
    """The contact reads the wheel kinematics that the generated function computes together with M and
    F (one CSE): they must be the stand-alone function's, for every wheel, at the state just evaluated."""
    model = Model(rover, Terrain.flat(-10.0, half_size=1.0))
    rng = np.random.default_rng(5)
    for _ in range(20):
        x = rng.normal(0.0, 0.5, NX)
        model.mass_and_force(x)
        seen = np.ctypeslib.as_array(model.sim.wk).reshape(4, -1)
        expected = model.wheel_kinematics(x)
        assert np.allclose(seen, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


def test_symmetric_drop_gives_no_roll(rover):
    preload = rover.s_structure.preload["fl"]
    same = {f"s_structure.preload.{w}.{t}.m0": getattr(preload, t).m0
            for w in WHEELS for t in ("tau_1", "tau_2")}
    symmetric = with_overrides(rover, same)
    model = Model(symmetric, Terrain.flat(0.0, half_size=2.0), gammas=(2.0, 240.0, 120.0, 0.5, 84.0, 0.0))
    x = drop_state("horizontal")
    x[5] = 0.0  # no initial roll
    result = simulate(model, x, 0.4, integrator="dopri5")
    assert result.channels["contacts"].max() >= 4
    assert np.max(np.abs(result.channels["roll"])) < 1e-6  # rounding only
    assert np.max(np.abs(result.states[:, 6])) < 1e-6  # bogie angle
    assert np.max(np.abs(result.channels["Bl_z"] - result.channels["Br_z"])) < 1e-7


def _centroid_contact_energy(rover, depth):
    """Potential of the vertical contact force of a level wheel sunk by `depth` (independent of the C
    code): k p_c^sigma with p_c = R (1 - sin a / a), a = acos(1 - d / R), integrated over the depth."""
    R, g = rover.geometry.wheel_radius, rover.ground

    def force(d):
        a = np.arccos(1.0 - d / R)
        return g.stiffness * (R * (1.0 - np.sin(a) / a)) ** g.exponent if a > 1e-9 else 0.0

    return quad(force, 0.0, depth)[0] if depth > 0 else 0.0


def test_static_rest_height_equals_an_independent_equilibrium(rover):
    """Minimise gravity + spring + contact potential over (z, pitch, roll, phi, betas) and compare the
    left pin height with the simulated rest on frictionless ground."""
    model = Model(rover, Terrain.flat(0.0, half_size=2.0), joint_damping=np.full(8, 0.5))
    masses = _body_masses(rover)
    free = [2, 4, 5, 6, *range(7, 15)]

    def state(v):
        x = np.zeros(NX)
        x[free] = v
        return x

    def potential(v):
        x = state(v)
        gravity = rover.ground.gravity * masses @ model.mass_centres(x)[:, 2]
        return gravity + _spring_energy(rover, x[7:15]) + _contact_energy(model, rover, x)

    v0 = np.zeros(len(free))
    v0[0] = 0.206
    best = minimize(potential, v0, method="Nelder-Mead",
                    options={"xatol": 1e-8, "fatol": 1e-10, "maxiter": 40000, "maxfev": 40000})
    z_static = model.points(state(best.x))[0, 1, 2]

    x = np.zeros(NX)
    x[2] = 0.21
    result = simulate(model, x, 1.2, integrator="dopri5")
    z_sim = result.channels["Bl_z"][-1]
    assert abs(result.channels["Bl_z"][-1] - result.channels["Bl_z"][-100]) < 2e-5  # at rest
    assert abs(z_sim - z_static) < 1e-4


LEGS = [(7 + 2 * w, 8 + 2 * w, 15 + w, 19 + w) for w in range(4)]  # beta_1, beta_2, steer, wheel


def _arrow_mask():
    """True where a leg's speed meets another leg's: the entries the compiled solves take as zero."""
    other = np.zeros((NDOF, NDOF), dtype=bool)
    for a, leg in enumerate(LEGS):
        for b, leg2 in enumerate(LEGS):
            if a != b:
                other[np.ix_(leg, leg2)] = True
    return other


def test_mass_matrix_and_force_slopes_keep_the_arrow_pattern(rover):
    """Legs couple only through the base: the structured Cholesky and LU rely on it."""
    model = Model(rover, Terrain.flat(0.0, half_size=2.0), gammas=(0.3, 2e3, 1e3, 0.2, 1e3, 0.01))
    rng = np.random.default_rng(5)
    other = _arrow_mask()
    for _ in range(10):
        x = drop_state("horizontal")
        x[2] = 0.15  # the wheels in the ground
        x[3:7] += rng.normal(0.0, 0.02, 4)
        x[7:NDOF] += rng.normal(0.0, 0.1, NDOF - 7)
        x[NDOF:] = rng.normal(0.0, 0.5, NDOF)
        M, _ = model.mass_and_force(x)
        D, _ = model.force_slopes(x)
        assert model.sim.n_contacts >= 2 and np.count_nonzero(D[7:, :7]) > 0  # the contact is in D
        assert not np.any(M[other]) and not np.any(D[other])


def test_structured_solves_equal_dense_ones(rover):
    """The accelerations (structured Cholesky) and the iteration-matrix solves (structured LU, with its
    dense fallback for a leg block that pivoting within the block cannot handle, or an entry off the
    arrow) equal numpy's."""
    import ctypes

    model = Model(rover, Terrain.flat(0.0, half_size=2.0))
    rng = np.random.default_rng(11)
    x = drop_state("horizontal")
    x[2] = 0.2
    x[NDOF:] = rng.normal(0.0, 0.5, NDOF)
    M, f = model.mass_and_force(x)
    np.testing.assert_allclose(model.rhs(0.0, x)[NDOF:], np.linalg.solve(M, f), rtol=1e-10, atol=1e-12)
    solve = model.lib.am_arrow_solve
    dp = ctypes.POINTER(ctypes.c_double)
    solve.argtypes, solve.restype = [dp, dp], ctypes.c_int
    other = _arrow_mask()

    def arrow_solve(A, b):
        A, x = np.ascontiguousarray(A, dtype=float), np.array(b, dtype=float)
        path = solve(A.ctypes.data_as(dp), x.ctypes.data_as(dp))
        return path, x

    for _ in range(5):
        A = rng.normal(0.0, 1.0, (NDOF, NDOF)) + 5 * np.eye(NDOF)
        A[other] = 0.0
        b = rng.normal(0.0, 1.0, NDOF)
        path, sol = arrow_solve(A, b)
        assert path == 1
        np.testing.assert_allclose(sol, np.linalg.solve(A, b), rtol=1e-9, atol=1e-12)
    # a singular leg block in a regular matrix: the base rows and columns carry the rank
    A = np.eye(NDOF)
    A[np.ix_(LEGS[1], LEGS[1])] = 0.0
    for k, j in enumerate(LEGS[1]):
        A[j, k], A[k, j] = 1.0, 1.0
    A[:4, :4] = 0.0
    b = rng.normal(0.0, 1.0, NDOF)
    path, sol = arrow_solve(A, b)
    assert path == 2
    np.testing.assert_allclose(sol, np.linalg.solve(A, b), rtol=1e-12, atol=1e-12)
    # a slope coupling two legs (none of the shipped forces has one) is solved densely too
    A = rng.normal(0.0, 1.0, (NDOF, NDOF)) + 5 * np.eye(NDOF)
    A[other] = 0.0
    A[LEGS[0][1], LEGS[2][3]] = 0.5
    path, sol = arrow_solve(A, b)
    assert path == 2
    np.testing.assert_allclose(sol, np.linalg.solve(A, b), rtol=1e-9, atol=1e-12)
    assert arrow_solve(np.zeros((NDOF, NDOF)), b)[0] == 0
