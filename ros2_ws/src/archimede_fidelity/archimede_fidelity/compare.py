"""A simulated drop against a recording, every recorded channel, with the nuisances fitted.

What a comparison fits besides the physics, for every run (a candidate at its values):
  time shift   the simulation releases at t = 0; the recording's release (events.free_fall) maps
               there when its free fall is ballistic, else its impact is aligned with the run's;
               the shift is then searched SHIFT_FRAMES frames either side and reported with the
               interval its chi^2 curvature gives.
  offsets      each channel's vertical (or angle) offset between what was filmed and the model's
               point: in closed form per shift, the free fall's own offset (the mean difference
               between release and impact, good to the release's set-up tolerance: a release
               1.5 mm off moves the free fall, not the rest) weighed against the mean difference
               after the impact (good to its spread there: a model error does not average down);
               never held fixed from one sample.
  set-up       the release height and attitude (archimede_fidelity.nuisance): each run is given
               with its slopes d(channel)/d(initial value), from two runs of the same model either
               side of the set-up; the change within its prior (the set-up tolerance, or the
               attitude's measured sigma) is fitted jointly with the offsets, in closed form per
               shift, and reported with its sigma: a release 1 mm high lands 1 % faster, which
               would otherwise read as a stiffer or softer leg.
  discrepancy  with a calibration (identify.calibrate), what the calibrated model still misses on
               another recording of the same rig is added to every run (model and rig never agree
               exactly in form; a lab diagnoses the change against that).
The cost is chi^2: residuals over each channel's noise sigma, from the impact on (before it only
gravity acts, so a difference there is the measurement's), plus the offsets' priors.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from archimede_fidelity.events import PHASES, Phase
from archimede_fidelity.reach import Reach
from archimede_fidelity.recording import CHANNELS, Recording

SHIFT_FRAMES = 1.5  # frames either side of the alignment the shift may move
SHIFT_STEP = 5e-4  # s: grid of the shift search before its parabolic refinement
SHIFT_COARSE = 4  # the search's first pass takes every 4th grid point (2 ms), then the best's neighbours
SET_UP_LIMIT = 2.0  # prior sigmas a set-up change may take at most


@dataclass(frozen=True)
class Setting:
    """What stays fixed over a diagnosis: the recording, its noise, events, phases and window."""

    recording: Recording
    sigma: dict[str, float]  # channel -> noise sigma used as weight (recording and calibration)
    release: float  # recording clock
    impact: float
    align: str  # "release" or "impact"
    phases: list[Phase]
    window_end: float  # simulation clock
    gravity: float
    tolerance: dict[str, float]  # channel -> prior sigma of its offset
    holdout_from: float | None = None
    discrepancy: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)  # ch -> (t_sim, d)
    floor: float | None = None  # chi^2/N the calibrations could not get below between themselves
    reach: Reach | None = None  # the calibrations' release states, for the spread beyond them

    @property
    def channels(self) -> list[str]:
        return list(self.recording.channels)

    def compare_run(
        self, t_sim, raw: dict[str, np.ndarray], nuisances: tuple[Nuisance, ...] = ()
    ) -> Comparison:
        """A drop run (the simulator's channels) against the recording (identify.Evaluator's call),
        the set-up `nuisances` fitted with it when given."""
        comp = compare(self, t_sim, {n: raw[CHANNELS[n]] for n in self.channels}, nuisances)
        comp.raw = raw
        return comp

    def locate(self, comp: Comparison):
        from archimede_fidelity.locate import locate

        return locate(comp)

    def separating(self, a: Comparison, b: Comparison) -> str:
        from archimede_fidelity.identify import separating_measurement

        return separating_measurement(a, b)


class FitResiduals:
    """What a drop's Comparison and a drive's (drive_compare.DriveComparison) reduce alike from
    their chi2, n and per-channel residuals: chi^2/N, and each channel's RMS over the samples a fit
    weighs (from `fit_start` on, short of the held-out ones) and over the held-out ones. Each class
    gives `sample_times(ch)`, when its channel's samples were, and `fit_start`."""

    @property
    def reduced(self) -> float:
        return self.chi2 / max(self.n, 1)

    def fitted_mask(self, ch: str) -> np.ndarray:
        t = self.sample_times(ch)
        m = t >= self.fit_start
        if self.setting.holdout_from is not None:
            m &= t < self.setting.holdout_from
        return m

    def rms(self, ch: str) -> float:
        r = self.residuals[ch][self.fitted_mask(ch)]
        return float(np.sqrt(np.mean(r**2))) if r.size else 0.0

    def holdout_rms(self, ch: str) -> float | None:
        """RMS over the held-out samples of a channel, which no fit has seen (None without them)."""
        if self.setting.holdout_from is None:
            return None
        r = self.residuals[ch][self.sample_times(ch) >= self.setting.holdout_from]
        return float(np.sqrt(np.mean(r**2))) if r.size else None


@dataclass
class Comparison(FitResiduals):
    setting: Setting
    shift: float
    shift_sigma: float
    offsets: dict[str, tuple[float, float]]  # channel -> (offset, sigma): added to the run
    chi2: float  # fitted samples plus offset priors
    n: int  # fitted samples, all channels
    residuals: dict[str, np.ndarray]  # channel -> run + offset - recording, every sample in the window
    masks: dict[str, np.ndarray]  # channel -> samples in the window
    t_sim: np.ndarray
    sim: dict[str, np.ndarray]  # the run's channels (recording names), discrepancy added
    holdout_chi2: float | None = None
    holdout_n: int = 0
    raw: dict[str, np.ndarray] = field(default_factory=dict)  # every channel of the run (simulator names)
    nuisances: dict[str, tuple[float, float]] = field(default_factory=dict)  # set-up -> (change, sigma)

    def sample_times(self, ch: str) -> np.ndarray:
        return self.setting.recording.t[self.masks[ch]]

    @property
    def fit_start(self) -> float:
        """The impact: before it only gravity acts, so a difference there is the measurement's."""
        return self.setting.impact

    def rms_text(self, ch: str) -> str:
        return f"{ch} {self.rms(ch) * 1e3:.2f} m{'m' if ch.endswith('_z') else 'rad'}"

    def phase_errors(self) -> list[dict]:
        """Per phase: its share of the fitted chi^2 (free fall against the same total, outside the
        fit), and per channel RMS and mean difference."""
        total = (
            sum(
                float(np.sum((self.residuals[c][self.fitted_mask(c)] / self.setting.sigma[c]) ** 2))
                for c in self.setting.channels
            )
            or 1.0
        )
        rows = []
        t_all = self.setting.recording.t
        for p in self.setting.phases:
            last = p.name == PHASES[-1]
            # the free fall is outside the fit (gravity alone acts there)
            row = {"phase": p.name, "start": p.start, "end": p.end, "share": 0.0, "channels": {},
                   "fitted": p.name != PHASES[0]}
            for c in self.setting.channels:
                t = t_all[self.masks[c]]
                m = (t >= p.start) & (t <= p.end if last else t < p.end)
                if self.setting.holdout_from is not None and p.name != "free fall":
                    m &= t < self.setting.holdout_from
                r = self.residuals[c][m]
                row["share"] += float(np.sum((r / self.setting.sigma[c]) ** 2)) / total
                row["channels"][c] = {
                    "samples": int(m.sum()),
                    "rms": float(np.sqrt(np.mean(r**2))) if r.size else 0.0,
                    "mean_difference": float(np.mean(r)) if r.size else 0.0,
                }
            rows.append(row)
        return rows

    def summary(self) -> dict:
        return {
            "chi2": self.chi2,
            "samples": self.n,
            "reduced_chi2": self.reduced,
            "shift": self.shift,
            "shift_sigma": self.shift_sigma,
            "offsets": {c: {"value": v, "sigma": s} for c, (v, s) in self.offsets.items()},
            "set_up": {k: {"change": v, "sigma": s} for k, (v, s) in self.nuisances.items()},
            "rms": {c: self.rms(c) for c in self.setting.channels},
            "holdout_chi2": self.holdout_chi2,
            "holdout_rms": {c: self.holdout_rms(c) for c in self.setting.channels},
            "holdout_samples": self.holdout_n,
        }


def sim_channels(t_sim, channels: dict[str, np.ndarray], names) -> dict[str, np.ndarray]:
    """The run's channels under the recording's names."""
    return {n: np.asarray(channels[CHANNELS[n]], float) for n in names}


def sim_impact(t_sim, z_sim, setting: Setting) -> float:
    """The run's impact found the way the recording's was (same detector, same noise threshold)."""
    from archimede_fidelity.events import free_fall

    ch = setting.recording.primary()
    step = max(setting.recording.frame / 4, float(np.median(np.diff(t_sim))))
    tt = np.arange(t_sim[0], min(t_sim[-1], setting.window_end), step)
    return free_fall(tt, np.interp(tt, t_sim, z_sim), setting.gravity, setting.sigma[ch]).impact


def _held_patterns(k: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, tuple, tuple]]:
    """Every way of holding some of k set-up numbers at a limit (-1, +1) and letting the rest loose
    (0), all loose left out (the free optimum, tried first): the pattern, the loose and held
    indices and their index tuples, made once per k."""
    if k not in _PATTERNS:
        rows = []
        for held in itertools.product((0, -1, 1), repeat=k):
            if not any(held):
                continue
            h = np.array(held, float)
            loose = np.flatnonzero(h == 0)
            fixed = np.flatnonzero(h != 0)
            rows.append((h, loose, fixed, np.ix_(loose, loose), np.ix_(loose, fixed)))
        _PATTERNS[k] = rows
    return _PATTERNS[k]


_PATTERNS: dict[int, list] = {}


def _solve_small(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x = b for the one- and two-unknown systems a held pattern leaves (the normal matrix is
    positive definite: its priors are on its diagonal), without LAPACK's per-call cost."""
    if b.size == 1:
        return b / a[0, 0]
    if b.size == 2:
        det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
        return np.array([(b[0] * a[1, 1] - a[0, 1] * b[1]) / det, (a[0, 0] * b[1] - a[1, 0] * b[0]) / det])
    return np.linalg.solve(a, b)


def _bounded_change(normal: np.ndarray, rhs: np.ndarray, prior: np.ndarray) -> np.ndarray:
    """The set-up changes minimising chi^2 (normal equations), each within SET_UP_LIMIT prior
    sigmas: where model-form error dwarfs the noise, the data would pull the set-up as far as it
    helps, beyond its tolerance and beyond where its slopes hold. Exact for the few set-up numbers
    there are: every way of holding some of them at a limit is solved and the best feasible kept."""
    k = rhs.size
    limit = SET_UP_LIMIT / np.sqrt(prior)
    free = -np.linalg.solve(normal, rhs)
    if np.all(np.abs(free) <= limit * (1 + 1e-9)):
        return free
    best, best_cost = np.zeros(k), 0.0
    bound = limit * (1 + 1e-9)
    for held, loose, fixed, ix_ll, ix_lf in _held_patterns(k):
        change = held * limit
        if loose.size:
            # the loose ones at their optimum with the held ones fixed
            sub = -_solve_small(normal[ix_ll], rhs[loose] + normal[ix_lf] @ change[fixed])
            if np.any(np.abs(sub) > bound[loose]):
                continue
            change[loose] = sub
        cost = 0.5 * change @ normal @ change + rhs @ change
        if cost < best_cost:
            best, best_cost = change, cost
    return best


@dataclass(frozen=True)
class Nuisance:
    """A set-up number fitted with every run through its linear effect on the run: the slope of each
    channel (recording names) on the simulation clock, and the prior sigma of the change."""

    name: str
    sigma: float
    t_sim: np.ndarray
    slopes: dict[str, np.ndarray]


def compare(
    setting: Setting, t_sim, sim: dict[str, np.ndarray], nuisances: tuple[Nuisance, ...] = ()
) -> Comparison:
    """The run (recording channel names, simulation clock) against the recording, nuisances fitted
    (the time shift and offsets always; the set-up changes in `nuisances` when given)."""
    rec = setting.recording
    t_sim = np.asarray(t_sim, float)
    sim = {
        c: np.asarray(v, float)
        + (np.interp(t_sim, *setting.discrepancy[c]) if c in setting.discrepancy else 0.0)
        for c, v in sim.items()
    }
    if setting.align == "release":
        s0 = -setting.release
    else:
        s0 = sim_impact(t_sim, sim[rec.primary()], setting) - setting.impact
    frame = rec.frame
    grid = s0 + np.arange(-SHIFT_FRAMES * frame, SHIFT_FRAMES * frame + 1e-12, SHIFT_STEP)
    end = min(setting.window_end, float(t_sim[-1]))
    masks = {c: (rec.t + grid.max() <= end) & (rec.t + grid.min() >= t_sim[0]) for c in rec.channels}
    k_n = len(nuisances)
    prior_n = np.array([1.0 / nu.sigma**2 for nu in nuisances])

    def evaluate(shift: float, keep: bool = False):
        per = []
        normal, rhs = np.diag(prior_n) if k_n else np.zeros((0, 0)), np.zeros(k_n)
        for c, z_rec in rec.channels.items():
            m = masks[c]
            t = rec.t[m]
            zs = np.interp(t + shift, t_sim, sim[c])
            slopes = np.array(
                [
                    np.interp(t + shift, nu.t_sim, nu.slopes[c]) if c in nu.slopes else np.zeros(t.size)
                    for nu in nuisances
                ]
            ).reshape(k_n, t.size)
            diff = z_rec[m] - zs
            w = 1.0 / setting.sigma[c] ** 2
            fit = t >= setting.impact
            held = None
            if setting.holdout_from is not None:
                held = t >= setting.holdout_from
                fit &= ~held
            pre = (t > setting.release + frame) & (t < setting.impact)
            tau = setting.tolerance[c]
            prior_w = 1.0 / tau**2 if pre.any() else 0.0
            c0 = float(np.mean(diff[pre])) if pre.any() else 0.0
            # After the impact a constant explains the run's difference only as well as its spread
            # there: a model error does not average down with more samples, so the data's weight
            # on the offset is one over that spread, not the noise over the sample count.
            post = diff[fit]
            spread = max(float(np.var(post)) if post.size > 1 else 0.0, setting.sigma[c] ** 2)
            data_w = 1.0 / spread if post.size else 0.0
            sw = data_w + prior_w
            mean_post = float(np.mean(post)) if post.size else 0.0
            off = (data_w * mean_post + prior_w * c0) / sw if sw > 0 else 0.0
            r = zs + off - z_rec[m]
            # the offset, the residual and the offset's prior term are linear in the set-up changes
            s_pre = slopes[:, pre].mean(axis=1) if pre.any() else np.zeros(k_n)
            s_post = slopes[:, fit].mean(axis=1) if post.size else np.zeros(k_n)
            d_off = (data_w * s_post + prior_w * s_pre) / sw if sw > 0 else np.zeros(k_n)
            d_r = slopes - d_off[:, None]
            d_prior = s_pre - d_off
            p0 = off - c0
            if k_n:
                normal = normal + w * d_r[:, fit] @ d_r[:, fit].T + prior_w * np.outer(d_prior, d_prior)
                rhs = rhs + w * d_r[:, fit] @ r[fit] + prior_w * d_prior * p0
            per.append((c, r, d_r, fit, held, w, prior_w, p0, d_prior, off, d_off, sw))
        change = _bounded_change(normal, rhs, prior_n) if k_n else np.zeros(0)
        chi2, n, hchi2, hn, offsets, resid = float(prior_n @ change**2) if k_n else 0.0, 0, 0.0, 0, {}, {}
        for c, r, d_r, fit, held, w, prior_w, p0, d_prior, off, d_off, sw in per:
            r = r + change @ d_r if k_n else r
            chi2 += w * float(np.sum(r[fit] ** 2)) + prior_w * (p0 + float(d_prior @ change)) ** 2
            n += int(fit.sum())
            if held is not None:
                hchi2 += w * float(np.sum(r[held] ** 2))
                hn += int(held.sum())
            if keep:
                offsets[c] = (off - float(d_off @ change), 1.0 / math.sqrt(sw) if sw > 0 else math.inf)
                resid[c] = r
        # sigma from the curvature, scaled by the fit's dispersion: model error is not noise
        cov = np.linalg.inv(normal) * max(1.0, chi2 / max(n, 1)) if k_n else np.zeros((0, 0))
        fitted = {nu.name: (float(change[i]), float(math.sqrt(cov[i, i]))) for i, nu in enumerate(nuisances)}
        return chi2, n, offsets, resid, hchi2, hn, fitted, change

    costs = _shift_costs(lambda s: evaluate(s)[0], grid)
    k = int(np.argmin(costs))
    shift, sigma_s = float(grid[k]), SHIFT_STEP
    if 0 < k < grid.size - 1:
        c0, c1, c2 = costs[k - 1], costs[k], costs[k + 1]
        curv = (c0 - 2 * c1 + c2) / SHIFT_STEP**2
        if curv > 0:
            shift += 0.5 * SHIFT_STEP * (c0 - c2) / (c0 - 2 * c1 + c2)
            sigma_s = math.sqrt(2.0 / curv)
    else:
        sigma_s = math.inf  # at the edge of the search: the alignment is not where the data says
    chi2, n, offsets, resid, hchi2, hn, fitted, change = evaluate(shift, keep=True)
    for i, nu in enumerate(nuisances):  # the run as compared: its set-up changes applied
        for c in sim:
            if c in nu.slopes:
                sim[c] = sim[c] + change[i] * np.interp(t_sim, nu.t_sim, nu.slopes[c])
    return Comparison(
        setting,
        shift,
        sigma_s,
        offsets,
        chi2,
        n,
        resid,
        masks,
        t_sim,
        sim,
        hchi2 if setting.holdout_from is not None else None,
        hn,
        nuisances=fitted,
    )


def _shift_costs(cost, grid: np.ndarray) -> np.ndarray:
    """The cost on the shift grid where the search needs it: every SHIFT_COARSE-th point, then every
    point within SHIFT_COARSE of the best of those, and the best's neighbours (for the parabola),
    the rest left at infinity (the cost is smooth over a frame: a run and a recording slide past
    each other). Why: each point is a whole fit of the offsets and the set-up; the full grid was
    most of a diagnosis's time."""
    costs = np.full(grid.size, np.inf)
    done = np.zeros(grid.size, bool)

    def at(indices) -> None:
        for i in indices:
            if 0 <= i < grid.size and not done[i]:
                costs[i], done[i] = cost(grid[i]), True

    at(np.unique(np.r_[np.arange(0, grid.size, SHIFT_COARSE), grid.size - 1]))
    k = int(np.argmin(costs))
    at(range(k - SHIFT_COARSE, k + SHIFT_COARSE + 1))
    while True:
        k = int(np.argmin(costs))
        if all(done[i] for i in (k - 1, k + 1) if 0 <= i < grid.size):
            return costs
        at((k - 1, k + 1))


def setting_for(
    recording: Recording,
    *,
    gravity: float,
    window_end: float,
    holdout: str | None = None,
    extra_sigma: dict[str, float] | None = None,
    discrepancy: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
    floor: float | None = None,
) -> Setting:
    """The fixed part of a diagnosis: noise (the scenario's, else measured), events, phases, priors.
    `extra_sigma` adds (in quadrature) the noise of a calibration recording whose discrepancy is
    added to every run."""
    from archimede_fidelity.events import drop_phases, free_fall, noise_sigma
    from archimede_fidelity.recording import HEIGHTS, RecordingError

    primary = recording.primary()
    if primary not in HEIGHTS:
        raise RecordingError(
            f"{recording.source}: needs a height channel ({', '.join(HEIGHTS)}) to find "
            "the release and the impact"
        )
    scen = recording.scenario
    z = recording.channels[primary]
    rough = noise_sigma(recording.t, z)
    sigma0 = scen.noise.get(primary, rough)
    ff = free_fall(recording.t, z, gravity, sigma0)
    sigma = {}
    for c, v in recording.channels.items():
        s = scen.noise.get(c) or noise_sigma(recording.t, v, ff.release if ff.hang_samples >= 8 else None)
        sigma[c] = math.hypot(s, (extra_sigma or {}).get(c, 0.0))
    ballistic = ff.samples >= 4 and not ff.excludes(gravity)
    phases = drop_phases(recording.t, z, ff.impact, sigma[primary], start=ff.release)
    holdout_from = None
    if holdout is not None:
        names = [p.name for p in phases]
        if holdout not in names[1:]:
            raise ValueError(f"holdout: must be one of {names[2:]}, got {holdout!r}")
        holdout_from = phases[names.index(holdout)].start
    tolerance = {c: scen.tolerance(c) for c in recording.channels}
    return Setting(
        recording,
        sigma,
        ff.release,
        ff.impact,
        "release" if ballistic else "impact",
        phases,
        window_end,
        gravity,
        tolerance,
        holdout_from,
        dict(discrepancy or {}),
        floor,
    )
