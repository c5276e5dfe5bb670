"""Where a run and the recording differ, and how, in a modeller's words.

The shares of chi^2 by phase (free fall, compression, rebound, settling, rest) and by channel, the
features a modeller reads first on the primary channel (falling speed before the impact, early
braking, deflection, impact to lowest point, first rebound above rest, settling time), and the
free fall's gravity with its interval: "not ballistic" is said only when that interval excludes g.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from archimede_fidelity.compare import Comparison
from archimede_fidelity.events import REST_SHARE, FreeFall, free_fall

EARLY_WINDOW = 0.04  # s after the impact over which the early braking is averaged


def features(t, z, impact: float) -> dict[str, float]:
    """Deflection (rest minus lowest), rest height, time from impact to the lowest point, first
    rebound above rest, mean deceleration over EARLY_WINDOW after the impact, and settling time."""
    t, z = np.asarray(t, float), np.asarray(z, float)
    after = t >= impact
    rest = float(np.median(z[t >= t[0] + (1 - REST_SHARE) * (t[-1] - t[0])]))
    lowest = int(np.argmin(np.where(after, z, np.inf)))
    tail = z[lowest:]
    rising = np.nonzero(np.diff(tail) < 0)[0]
    peak = float(tail[int(rising[0])]) if rising.size else float(tail.max())
    rate = np.gradient(z, t)
    early = (
        float(np.interp(impact + EARLY_WINDOW, t, rate)) - float(np.interp(impact, t, rate))
    ) / EARLY_WINDOW
    band = max(0.002, 0.05 * (rest - z[lowest]))
    outside = np.nonzero((np.abs(z - rest) > band) & after)[0]
    settle = float(t[outside[-1]]) if outside.size else float(t[lowest])
    return {
        "rest_height": rest,
        "deflection": rest - float(z[lowest]),
        "impact_to_lowest": float(t[lowest]) - impact,
        "rebound_above_rest": peak - rest,
        "early_deceleration": early,
        "settling_time": settle - impact,
    }


@dataclass
class Location:
    comparison: Comparison
    phases: list[dict]
    channels: dict[str, float]  # channel -> share of chi^2
    features: dict[str, dict[str, float]]
    free_fall: FreeFall
    worst_phase: str
    findings: list[str]

    def as_dict(self) -> dict:
        ff = self.free_fall
        return {
            "comparison": self.comparison.summary(),
            "phases": self.phases,
            "channel_shares": self.channels,
            "features": self.features,
            "worst_phase": self.worst_phase,
            "findings": self.findings,
            "free_fall": {
                "release": ff.release,
                "release_sigma": ff.release_sigma,
                "impact": ff.impact,
                "gravity": ff.gravity,
                "gravity_interval": list(ff.gravity_interval()),
                "samples": ff.samples,
                "hang_samples": ff.hang_samples,
                "hang_height": ff.hang_height,
            },
            "alignment": self.comparison.setting.align,
        }


def locate(comp: Comparison) -> Location:
    s = comp.setting
    rec = s.recording
    primary = rec.primary()
    rows = comp.phase_errors()
    compared = [r for r in rows[1:] if s.holdout_from is None or r["start"] < s.holdout_from]
    worst = max(compared, key=lambda r: r["share"])
    total = (
        sum(float(np.sum((comp.residuals[c][comp.fitted_mask(c)] / s.sigma[c]) ** 2)) for c in s.channels)
        or 1.0
    )
    shares = {
        c: float(np.sum((comp.residuals[c][comp.fitted_mask(c)] / s.sigma[c]) ** 2)) / total
        for c in s.channels
    }
    m = comp.masks[primary]
    t_rec, z_rec = rec.t[m], rec.channels[primary][m]
    z_run = z_rec + comp.residuals[primary]
    f_rec, f_run = features(t_rec, z_rec, s.impact), features(t_rec, z_run, s.impact)
    feats = {
        k: {"simulated": f_run[k], "recorded": f_rec[k], "difference": f_run[k] - f_rec[k]} for k in f_rec
    }
    ff = free_fall(rec.t, rec.channels[primary], s.gravity, s.sigma[primary])
    findings = [
        f"{worst['share'] * 100:.0f} % of chi^2 is in the {worst['phase']} phase "
        f"({worst['start']:.3f}-{worst['end']:.3f} s on the recording's clock)"
    ]
    if len(shares) > 1:
        top = max(shares, key=shares.get)
        findings.append(f"by channel, {top} holds {shares[top] * 100:.0f} % of it")
    findings += _findings(feats, ff, s.gravity, s.sigma[primary])
    return Location(comp, rows, shares, feats, ff, worst["phase"], findings)


def _findings(f: dict[str, dict[str, float]], ff: FreeFall, g: float, sigma: float) -> list[str]:
    out = []
    low, high = ff.gravity_interval()
    if ff.excludes(g):
        out.append(
            f"the recording's free fall is not ballistic at g: fitted {ff.gravity:.2f} m/s^2 "
            f"(95 %: {low:.2f}-{high:.2f}, {ff.samples} samples) against {g:.2f}: its time base, "
            "scale or release is off there (the measurement, not the rover); the impacts are "
            "aligned instead of the releases"
        )
    band = max(3 * sigma, 1e-3)
    d = f["deflection"]
    if abs(d["difference"]) > max(band, 0.1 * d["recorded"]):
        out.append(
            f"the model's impact deflection is {d['simulated'] * 1e3:.1f} mm against the recording's "
            f"{d['recorded'] * 1e3:.1f} mm: "
            + ("too stiff at impact" if d["difference"] < 0 else "too soft at impact")
        )
    r = f["rest_height"]
    if abs(r["difference"]) > band:
        out.append(
            f"at rest the model stands {abs(r['difference']) * 1e3:.1f} mm "
            + ("lower" if r["difference"] < 0 else "higher")
            + " than the recording (offset fitted)"
        )
    e = f["early_deceleration"]
    if abs(e["difference"]) > max(2.0, 0.5 * abs(e["recorded"])):
        out.append(
            f"over the first {EARLY_WINDOW * 1e3:.0f} ms after the impact the model brakes at "
            f"{e['simulated']:.1f} m/s^2 on average, the recording at {e['recorded']:.1f}"
        )
    s = f["settling_time"]
    if s["simulated"] > 1.5 * s["recorded"] + 0.02:
        out.append(
            f"the model settles in {s['simulated']:.2f} s after impact against {s['recorded']:.2f} s: "
            "it loses energy too slowly"
        )
    elif s["recorded"] > 1.5 * s["simulated"] + 0.02:
        out.append(
            f"the model settles in {s['simulated']:.2f} s after impact against {s['recorded']:.2f} s: "
            "it loses energy too fast"
        )
    b = f["rebound_above_rest"]
    if abs(b["difference"]) > max(band, 0.3 * abs(b["recorded"])):
        out.append(
            f"its first rebound rises {b['simulated'] * 1e3:.1f} mm above rest against "
            f"{b['recorded'] * 1e3:.1f} mm"
        )
    return out
