"""The paper's indices and the impact alignment, on synthetic drops whose answers are known."""

import numpy as np
import pytest

from archimede_sim.studies.metrics import (
    deflection,
    drop_indices,
    marker_offset,
    release_height,
    rms_error,
    touchdown_time,
)
from archimede_sim.studies.reference import ReferenceError, load_reference

G = 9.81


def synthetic_drop(t, release=0.0, fall=0.05, z0=0.28, rest=0.2, zeta=0.3):
    """Free fall from rest at `release` for `fall` metres, then a damped spring settling to `rest`.

    The spring's stiffness makes its force at touchdown zero (omega^2 (z_c - rest) = g), so the
    acceleration is continuous and the braking grows from the contact on, as in a real drop.
    """
    t_c = release + np.sqrt(2 * fall / G)
    z_c = z0 - fall
    omega = np.sqrt(G / (z_c - rest))
    v_c = -G * (t_c - release)
    z = np.where(t < release, z0, z0 - 0.5 * G * (np.maximum(t, release) - release) ** 2)
    s = np.maximum(t - t_c, 0.0)
    wd = omega * np.sqrt(1 - zeta**2)
    # x(s) = rest + e^{-zeta w s}(A cos + B sin), continuous in z and dz/dt at contact.
    a = z_c - rest
    b = (v_c + zeta * omega * a) / wd
    settle = rest + np.exp(-zeta * omega * s) * (a * np.cos(wd * s) + b * np.sin(wd * s))
    return np.where(t < t_c, z, settle), t_c


def test_touchdown_is_found_at_the_first_braking():
    t = np.arange(0.0, 1.5, 1e-3)
    z, t_c = synthetic_drop(t, release=0.004)
    assert touchdown_time(t, z, G) == pytest.approx(t_c, abs=0.01)
    assert touchdown_time(t, z, G) >= t_c  # braking shows only after contact
    # A coarse camera-like sampling with 0.2 mm noise still finds it within two frames.
    tc = np.arange(0.0076, 1.5, 0.0091)
    zc, _ = synthetic_drop(tc, release=0.004)
    zc = zc + np.random.default_rng(3).normal(0.0, 2e-4, tc.size)
    assert touchdown_time(tc, zc, G) == pytest.approx(t_c, abs=0.02)


def test_alignment_recovers_a_clock_offset_and_identical_drops_have_zero_errors():
    t_sim = np.arange(0.0, 1.2, 5e-4)
    z_sim, _ = synthetic_drop(t_sim)
    t_ref = np.arange(0.0076, 2.0, 0.0091)
    z_ref, _ = synthetic_drop(t_ref, release=0.25)     # the camera started 0.25 s before release
    idx = drop_indices(t_sim, z_sim, t_ref, z_ref, gravity=G)
    assert idx.time_shift == pytest.approx(-0.25, abs=0.005)
    assert idx.deflection_error == pytest.approx(0.0, abs=0.01)
    assert idx.at_rest_error == pytest.approx(0.0, abs=1e-3)
    assert idx.rms < 1e-3


def test_indices_follow_equations_10_and_11():
    t = np.arange(0.0, 1.2, 5e-4)
    z_ref, _ = synthetic_drop(t, rest=0.2)
    z_sim, _ = synthetic_drop(t, rest=0.21)
    idx = drop_indices(t, z_sim, t, z_ref, gravity=G)
    # eq. (11): ratio of the heights at rest
    assert idx.at_rest_error == pytest.approx(idx.at_rest / idx.at_rest_reference - 1)
    assert idx.at_rest_error == pytest.approx(0.21 / 0.2 - 1, abs=2e-3)
    # eq. (10): ratio of z(1 s) - min z
    assert idx.deflection == pytest.approx(deflection(t, z_sim))
    assert idx.deflection_error == pytest.approx(
        (z_sim[t <= 1.0][-1] - z_sim.min()) / (z_ref[t <= 1.0][-1] - z_ref.min()) - 1, abs=1e-3)


def test_marker_offset_is_the_difference_of_the_release_heights_and_moves_only_the_rest_index():
    t_sim = np.arange(0.0, 1.2, 5e-4)
    z_sim, _ = synthetic_drop(t_sim, z0=0.2816, rest=0.2019)
    t_ref = np.arange(0.0076, 1.5, 0.0091)
    z_ref, _ = synthetic_drop(t_ref, release=0.004, z0=0.2760, rest=0.1963)  # 5.6 mm lower, throughout
    assert release_height(t_sim, z_sim, G) == pytest.approx(0.2816, abs=1e-5)
    assert release_height(t_ref, z_ref, G) == pytest.approx(0.2760, abs=2e-4)
    offset = marker_offset(t_sim, z_sim, t_ref, z_ref, G)
    assert offset == pytest.approx(0.0056, abs=2e-4)
    raw = drop_indices(t_sim, z_sim, t_ref, z_ref, gravity=G)
    placed = drop_indices(t_sim, z_sim, t_ref, z_ref, gravity=G, marker_offset=offset)
    assert raw.at_rest_error == pytest.approx(0.2019 / 0.1963 - 1, abs=1e-3)
    assert placed.at_rest_error == pytest.approx(0.0, abs=1e-3)
    assert placed.deflection_error == pytest.approx(raw.deflection_error, abs=1e-12)
    assert placed.marker_offset == offset
    with pytest.raises(ValueError, match="marker_offset"):
        drop_indices(t_sim, z_sim, t_ref, z_ref, gravity=G, marker_offset=float("nan"))


def test_rms_on_a_common_time_base():
    t_a = np.linspace(0.0, 1.0, 101)
    t_b = np.linspace(0.5, 2.0, 37)
    assert rms_error(t_a, 2 * t_a + 0.003, t_b, 2 * t_b) == pytest.approx(0.003, rel=1e-9)
    with pytest.raises(ValueError, match="do not overlap"):
        rms_error(t_a, t_a, t_b + 5.0, t_b)


def test_a_series_that_does_not_fall_is_refused():
    t = np.linspace(0.0, 1.0, 100)
    with pytest.raises(ValueError, match="does not fall"):
        touchdown_time(t, np.full_like(t, 0.2), G)


def test_reference_csv_loads_and_bad_files_name_the_line(tmp_path):
    t = np.arange(0.0076, 0.5, 0.0091)
    z, _ = synthetic_drop(t, release=0.004)
    good = tmp_path / "pin.csv"
    rows = "".join(f"{a},{b},{b}\n" for a, b in zip(t, z, strict=True))
    good.write_text("Time,Amplitude,Smoothed\n" + rows)
    ref = load_reference(good)
    np.testing.assert_allclose(ref.z, z)
    bad = tmp_path / "bad.csv"
    bad.write_text("Time,Amplitude,Smoothed\n0.1,0.2,0.2\n0.2,x,0.2\n")
    with pytest.raises(ReferenceError, match="line 3: not a number"):
        load_reference(bad)
    bad.write_text("t,z\n0.1,0.2\n")
    with pytest.raises(ReferenceError, match="header must be Time,Amplitude,Smoothed"):
        load_reference(bad)
    bad.write_text("Time,Amplitude,Smoothed\n" + "".join(f"{0.1 - 0.01 * k},1,1\n" for k in range(12)))
    with pytest.raises(ReferenceError, match="line 3: Time must increase"):
        load_reference(bad)
    with pytest.raises(ReferenceError, match="column"):
        load_reference(good, column="Time")


def test_the_packaged_experiment_gives_its_documented_figures():
    from archimede_sim.studies.reference import default_reference

    path = default_reference()
    assert path is not None, "the package must carry the drop-test experiment"
    ref = load_reference(path)
    # Its README: release near t = 0.004 s, first braking about 0.107 s later; z(1 s) 0.196 m,
    # deflection z(1 s) - min z about 0.0515 m.
    assert 0.105 < touchdown_time(ref.t, ref.z) < 0.125
    assert deflection(ref.t, ref.z) == pytest.approx(0.0515, abs=1e-3)
    assert np.interp(1.0, ref.t, ref.z) == pytest.approx(0.196, abs=1e-3)
