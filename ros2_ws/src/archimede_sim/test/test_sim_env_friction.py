"""Makkar friction synthesis: the curve meets its four engineering numbers; cache and shipped values."""

import dataclasses
import json

import numpy as np
import pytest

from archimede_description import load_rover
from archimede_sim.studies import friction
from archimede_sim.studies.friction import makkar_gammas, makkar_mu, synthesise

# The paper's authors' fitted coefficients, from their public simulator (their own parameters).
AUTHORS = (2.0430, 239.1462, 120.0534, 0.5, 84.4111, 0.0)


@dataclasses.dataclass(frozen=True)
class _Friction:
    mu_static: float
    mu_kinetic: float
    v_static: float
    v_kinetic: float


def _curve_properties(gammas):
    v = np.geomspace(1e-6, 2.0, 20001)
    mu = makkar_mu(v, gammas)
    return v, mu


def test_default_curve_peaks_at_mu_s_near_v_s_and_settles_to_mu_k():
    f = load_rover().friction
    gammas = makkar_gammas(f)
    assert len(gammas) == 6 and all(g >= 0.0 for g in gammas)
    v, mu = _curve_properties(gammas)
    assert mu.max() == pytest.approx(f.mu_static, rel=0.01)
    assert v[mu.argmax()] == pytest.approx(f.v_static, rel=0.1)
    settled = mu[v >= f.v_kinetic]
    np.testing.assert_allclose(settled, f.mu_kinetic, rtol=0.02)
    assert np.all(np.diff(mu[v < 0.9 * f.v_static]) > 0)  # a rise, not a jump, up to the peak
    # Odd in the slip speed: friction opposes the motion either way.
    np.testing.assert_allclose(makkar_mu(-v, gammas), -mu)


def test_shipped_default_is_what_a_fresh_synthesis_finds():
    """The seeded annealing is repeatable on one machine, but a last-bit difference in tanh between
    machines sends its chain elsewhere: what must hold everywhere is a fit as good as the shipped
    one and the same friction curve to well within what the paper's four numbers say (0.5 % of mu_s)."""
    f = load_rover().friction
    inputs = (f.mu_static, f.mu_kinetic, f.v_static, f.v_kinetic)
    shipped = friction.SHIPPED[inputs]
    fresh = makkar_gammas(f, use_cache=False)
    assert friction.objective(fresh, *friction._inputs(f)) <= 1.05 * friction.objective(
        shipped, *friction._inputs(f)) + 1e-9
    v = np.geomspace(1e-6, 2.0, 2001)
    np.testing.assert_allclose(makkar_mu(v, fresh), makkar_mu(v, shipped), atol=5e-3 * f.mu_static)


def test_recovers_the_authors_curve_from_its_four_numbers():
    v, mu = _curve_properties(AUTHORS)
    mu_s, v_s, mu_k = mu.max(), v[mu.argmax()], mu[-1]
    v_k = v[np.nonzero(np.abs(mu - mu_k) > 0.01 * mu_k)[0][-1]]
    ours = synthesise(mu_s, mu_k, v_s, v_k)
    np.testing.assert_allclose(makkar_mu(v, ours), mu, atol=0.02 * mu_s)


def test_cache_is_keyed_by_the_inputs(tmp_path, monkeypatch):
    monkeypatch.setenv("ARCHIMEDE_CACHE", str(tmp_path))
    monkeypatch.setattr(friction, "MAX_ITERATIONS", 50)  # a short search: only the caching is at stake
    a = _Friction(0.5, 0.35, 1e-3, 4e-3)
    first = makkar_gammas(a)
    files = list((tmp_path / "makkar").glob("*.json"))
    assert len(files) == 1 and json.loads(files[0].read_text())["gammas"] == list(first)
    assert makkar_gammas(a) == first
    makkar_gammas(_Friction(0.5, 0.35, 1e-3, 5e-3))
    assert len(list((tmp_path / "makkar").glob("*.json"))) == 2
    files[0].write_text("{corrupt")
    assert makkar_gammas(a) == first  # a damaged entry is recomputed, deterministically


def test_zero_friction_needs_no_synthesis():
    gammas = makkar_gammas(_Friction(0.0, 0.0, 1e-3, 2e-3))
    assert np.all(makkar_mu(np.linspace(-1, 1, 11), gammas) == 0.0)


def test_bad_inputs_name_the_field():
    with pytest.raises(ValueError, match="friction.v_kinetic"):
        makkar_gammas(_Friction(0.3, 0.2, 2e-3, 1e-3))
    with pytest.raises(ValueError, match="friction.mu_kinetic"):
        makkar_gammas(_Friction(0.2, 0.3, 1e-3, 2e-3))
    with pytest.raises(ValueError, match="friction.mu_kinetic"):
        makkar_gammas(_Friction(0.2, 0.0, 1e-3, 2e-3))
