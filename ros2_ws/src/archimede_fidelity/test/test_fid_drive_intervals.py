"""The pieces of a drive fit's interval and of a round's order, on numbers whose answer is known
(the coverage on concealed drives is test_fid_drive's: it takes minutes of re-simulation)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from archimede_fidelity import drive_intervals as di
from archimede_fidelity import identify
from archimede_fidelity.drive_candidates import DRIVE_CANDIDATES

US = np.array([0.10, 0.18, 0.23, 0.26, 0.29, 0.34, 0.42])  # a walk about a fit at 0.26
N = 400.0  # samples per block


def _blocks(minima, curvature=2e5):
    """runs x blocks of chi^2: each block a parabola least at its minimum, on N samples of noise."""
    chi2 = np.column_stack([curvature * (US - m) ** 2 + N for m in minima])
    return chi2, np.full(chi2.shape, N)


def test_the_least_point_is_the_vertex_between_the_walks_points():
    chi2 = 3e4 * (US - 0.2712) ** 2 + 50.0
    assert abs(di.least(US, chi2) - 0.2712) < 1e-9
    assert di.least(US, 3e4 * (US - 0.9) ** 2) == US[-1]  # beyond the walk: its end, not a guess


def test_blocks_that_agree_give_an_interval_about_the_fit_as_narrow_as_their_spread():
    chi2, n = _blocks([0.259, 0.261, 0.262, 0.258, 0.260, 0.263, 0.257, 0.261])
    est = di.block_estimates(US, chi2, n, 3)
    lo, hi, basis = di.span(0.26, est)
    assert lo < 0.26 < hi and hi - lo < 0.01
    assert basis["blocks"] == 8


def test_blocks_that_disagree_with_the_fit_widen_the_interval_to_hold_both():
    """Flat driving puts the parameter at 0.30, an obstacle's two blocks (heavier) at 0.22: the
    interval holds the fit and the blocks' median, not the fit alone."""
    chi2, n = _blocks([0.30, 0.301, 0.299, 0.302, 0.30, 0.22, 0.225])
    est = di.block_estimates(US, chi2, n, 3)
    lo, hi, basis = di.span(0.24, est)
    assert lo < 0.24 and hi > 0.30
    assert abs(basis["median"] - 0.30) < 0.003


def test_a_block_the_parameter_does_not_move_says_nothing_and_too_few_give_no_interval():
    chi2, n = _blocks([0.26, 0.27, 0.25])
    still = np.full((US.size, 1), N + 1.0)  # standing still: chi^2 within the noise's wobble
    est = di.block_estimates(US, np.hstack([chi2, still]), np.hstack([n, np.full((US.size, 1), N)]), 3)
    assert est.size == 3
    assert di.span(0.26, est[:2]) is None


def test_blocks_least_beyond_the_walk_take_the_interval_to_the_range_bound():
    """A parameter the drive hardly sees: most blocks least at one end of the walk or the other
    (their least could be anywhere beyond), so the interval is the whole range, not the walk."""
    chi2, n = _blocks([0.0, 0.01, 0.5, 0.6, 0.02, 0.7])  # minima beyond the walk's ends
    est = di.block_estimates(US, chi2, n, 3)
    lo, hi, basis = di.span(0.26, est, (US[0], US[-1]))
    assert (lo, hi) == (0.0, 1.0) and basis["beyond_walk"] == [3, 3]
    one, _n = _blocks([0.0, 0.25, 0.26, 0.27, 0.26])  # a single block beyond: counted at the end
    lo, hi, basis = di.span(0.26, di.block_estimates(US, one, _n, 3), (US[0], US[-1]))
    assert 0.0 < lo < 0.26 < hi < 1.0 and basis["beyond_walk"] == [1, 0]


def _score(name, support, held):
    cand = DRIVE_CANDIDATES[name]
    return identify.Score(cand, [identify.Trial({}, 1.0, 0.0, 0.0)], SimpleNamespace(holdout_chi2=held),
                          support=support)


def test_a_round_fits_first_the_supported_candidate_whose_best_run_predicts_the_held_out_part():
    """Rolling resistance ahead on support but its best run already worse on the held-out part than
    the model as it is; the wheel radius behind it, better there: with holdout_first the wheel
    radius is fitted first, without it (the drop's order) the rolling resistance is."""
    current = SimpleNamespace(holdout_chi2=40.0)
    scores = [_score("rolling_resistance", 900.0, 55.0), _score("wheel_radius", 150.0, 9.0),
              _score("latency", 5.0, 1.0)]  # below SUPPORT: never fitted
    first = [s.name for s in identify.fit_order(scores, current, holdout_first=True)]
    plain = [s.name for s in identify.fit_order(scores, current)]
    assert first == ["wheel_radius", "rolling_resistance"]
    assert plain == ["rolling_resistance", "wheel_radius"]
    no_holdout = SimpleNamespace(holdout_chi2=None)
    assert [s.name for s in identify.fit_order(scores, no_holdout, holdout_first=True)] == plain
