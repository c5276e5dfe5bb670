"""Where a re-simulated drive and its recording differ, in a driver's words.

The shares of chi^2 by segment (straight, turning, in place, stopped, obstacle) and by channel
group, and the features one reads first on a drive: how far it went and turned (ground truth,
else odometry), how late the wheels answer the commands (the lag of the wheel speeds that best
lines the two up), how hard the drive motors work while moving (mean effort), how low it stands
(ground truth z), how much the wheels slip (odometry's distance over ground truth's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from archimede_description import DRIVE_JOINTS
from archimede_fidelity.drive_compare import CHANNELS, DriveComparison

LAG_SEARCH_S = 0.25  # s either side
LAG_STEP_S = 0.002
PATH_STEP_S = 0.5  # s between the points a path's length is measured on


@dataclass
class DriveLocation:
    comparison: DriveComparison
    phases: list[dict]
    channels: dict[str, float]  # group -> share of chi^2
    features: dict[str, dict[str, float]]
    worst_phase: str
    findings: list[str]

    def as_dict(self) -> dict:
        return {
            "comparison": self.comparison.summary(),
            "segments": self.phases,
            "channel_shares": self.channels,
            "features": self.features,
            "worst_segment": self.worst_phase,
            "findings": self.findings,
        }


def _path_length(s) -> float:
    """Distance along the path, its positions averaged over PATH_STEP_S and taken that far apart
    (a tracker's noise summed over every sample would add a length of its own)."""
    from scipy.ndimage import uniform_filter1d

    if s is None or len(s) < 2 or s.t[-1] - s.t[0] <= PATH_STEP_S:
        return math.nan
    t = np.arange(s.t[0], s.t[-1], 0.01)
    width = int(round(PATH_STEP_S / 0.01))
    x, y = (uniform_filter1d(np.interp(t, s.t, s.values[k]), width, mode="nearest")[::width] for k in "xy")
    return float(np.sum(np.hypot(np.diff(x), np.diff(y))))


def _window(series, start: float, end: float):
    return None if series is None else series.window(start, end)


def wheel_lag(rec, sim, start: float, end: float) -> float | None:
    """The delay [s] of the recorded wheel speeds behind the re-simulated ones (positive: the
    recording answers later), by least squares over +-LAG_SEARCH_S; None without wheel speeds or motion."""
    if rec is None or sim is None:
        return None
    names = [
        f"{j}.velocity"
        for j in DRIVE_JOINTS
        if f"{j}.velocity" in rec.values and f"{j}.velocity" in sim.values
    ]
    if not names:
        return None
    t = np.arange(start + LAG_SEARCH_S, end - LAG_SEARCH_S, 0.005)
    if t.size < 20:
        return None

    def mean_speed(series, times):
        cols = []
        for n in names:
            v = series.values[n]
            ok = np.isfinite(v)
            cols.append(np.interp(times, series.t[ok], v[ok]))
        return np.mean(cols, axis=0)

    a = mean_speed(rec, t)
    if np.ptp(a) < 0.1:
        return None
    lags = np.arange(-LAG_SEARCH_S, LAG_SEARCH_S + 1e-9, LAG_STEP_S)
    costs = [float(np.mean((a - mean_speed(sim, t - lag)) ** 2)) for lag in lags]
    return float(lags[int(np.argmin(costs))])


def _moving_effort(series) -> float:
    if series is None:
        return math.nan
    vals = []
    for j in DRIVE_JOINTS:
        e, v = series.values.get(f"{j}.effort"), series.values.get(f"{j}.velocity")
        if e is None or v is None:
            continue
        m = np.isfinite(e) & np.isfinite(v) & (np.abs(v) > 0.2)
        if m.any():
            vals.append(np.mean(np.abs(e[m])))
    return float(np.mean(vals)) if vals else math.nan


def features(comp: DriveComparison) -> dict[str, dict[str, float]]:
    s = comp.setting
    d, raw = s.drive, comp.raw
    start, end = s.start, s.end if s.holdout_from is None else s.holdout_from
    out = {}

    def pair(name, rec, sim):
        if rec is not None and sim is not None and math.isfinite(rec) and math.isfinite(sim):
            out[name] = {"recorded": rec, "simulated": sim, "difference": sim - rec}

    truth_rec, truth_sim = _window(d.ground_truth, start, end), _window(raw.get("ground_truth"), start, end)
    odom_rec, odom_sim = _window(d.odom, start, end), _window(raw.get("odom"), start, end)
    ref_rec, ref_sim = (
        (truth_rec, truth_sim) if truth_rec is not None and len(truth_rec) > 1 else (odom_rec, odom_sim)
    )
    if ref_rec is not None and ref_sim is not None and len(ref_rec) > 1 and len(ref_sim) > 1:
        pair("distance", _path_length(ref_rec), _path_length(ref_sim))
        turn = [float(np.unwrap(x.values["yaw"])[-1] - x.values["yaw"][0]) for x in (ref_rec, ref_sim)]
        pair("heading_change", *turn)
    if truth_rec is not None and odom_rec is not None and len(truth_rec) > 1:
        pair(
            "odometry_over_truth",
            _path_length(odom_rec) / max(_path_length(truth_rec), 1e-9),
            _path_length(odom_sim) / max(_path_length(truth_sim), 1e-9)
            if truth_sim is not None
            else math.nan,
        )
    if truth_rec is not None and truth_sim is not None and len(truth_rec) and len(truth_sim):
        pair("stance_z", float(np.mean(truth_rec.values["z"])), float(np.mean(truth_sim.values["z"])))
    lag = wheel_lag(
        _window(d.joint_states, start, end), _window(raw.get("joint_states"), start, end), start, end
    )
    if lag is not None:
        out["wheel_lag"] = {"recorded": lag, "simulated": 0.0, "difference": -lag}
    pair(
        "drive_effort",
        _moving_effort(_window(d.joint_states, start, end)),
        _moving_effort(_window(raw.get("joint_states"), start, end)),
    )
    return out


def _findings(f: dict) -> list[str]:
    out = []
    if "wheel_lag" in f and abs(f["wheel_lag"]["recorded"]) >= 0.01:
        lag = f["wheel_lag"]["recorded"]
        out.append(
            f"the recorded wheels answer the commands {abs(lag) * 1e3:.0f} ms "
            + ("later" if lag > 0 else "earlier")
            + " than the re-simulated ones"
        )
    if "distance" in f and f["distance"]["recorded"] > 0.05:
        r = f["distance"]["simulated"] / f["distance"]["recorded"] - 1.0
        if abs(r) > 0.01:
            out.append(
                f"the re-simulation travels {abs(r) * 100:.1f} % {'further' if r > 0 else 'less far'} "
                f"({f['distance']['simulated']:.3f} m against {f['distance']['recorded']:.3f} m)"
            )
    if "heading_change" in f and abs(f["heading_change"]["difference"]) > 0.01:
        h = f["heading_change"]
        out.append(f"it turns {h['simulated']:.3f} rad against the recording's {h['recorded']:.3f} rad")
    if "stance_z" in f and abs(f["stance_z"]["difference"]) > 1e-3:
        z = f["stance_z"]["difference"]
        out.append(f"it stands {abs(z) * 1e3:.1f} mm {'higher' if z > 0 else 'lower'} than the recording")
    if "drive_effort" in f and abs(f["drive_effort"]["difference"]) > 0.02:
        e = f["drive_effort"]
        out.append(
            f"its drive motors work at {e['simulated']:.3f} N m while moving, the recording's at "
            f"{e['recorded']:.3f} N m"
        )
    if "odometry_over_truth" in f and abs(f["odometry_over_truth"]["difference"]) > 0.01:
        o = f["odometry_over_truth"]
        out.append(
            f"odometry over ground truth distance {o['simulated']:.3f} against {o['recorded']:.3f} "
            "(the wheels slip differently, or roll on another radius)"
        )
    return out


def locate_drive(comp: DriveComparison) -> DriveLocation:
    s = comp.setting
    rows = comp.phase_errors()
    total = (
        sum(float(np.sum((comp.residuals[c][comp.fitted_mask(c)] / s.sigma[c]) ** 2)) for c in s.channels)
        or 1.0
    )
    groups: dict[str, float] = {}
    for c in s.channels:
        share = float(np.sum((comp.residuals[c][comp.fitted_mask(c)] / s.sigma[c]) ** 2)) / total
        key = "joint " + c.rsplit(".", 1)[1] if c.startswith("joint.") else c.split(".")[0]
        groups[key] = groups.get(key, 0.0) + share
    worst = (
        max(rows, key=lambda r: r["share"]) if rows else {"phase": "none", "share": 0.0, "start": 0, "end": 0}
    )
    findings = (
        [
            f"{worst['share'] * 100:.0f} % of chi^2 is in a {worst['phase']} segment "
            f"({worst['start']:.2f}-{worst['end']:.2f} s)"
        ]
        if rows
        else []
    )
    if groups:
        top = max(groups, key=groups.get)
        findings.append(f"by channel, the {top} readings hold {groups[top] * 100:.0f} % of it")
    feats = features(comp)
    findings += _findings(feats)
    return DriveLocation(comp, rows, groups, feats, worst["phase"], findings)


def separating(a: DriveComparison, b: DriveComparison) -> str:
    """Where two candidates' re-simulations differ most against the noise: the channel (recorded
    here or not) and the time, so the next recording can tell them apart."""
    s = a.setting
    best = (0.0, "", 0.0, 0.0)
    for name, ch in CHANNELS.items():
        sa, sb = a.raw.get(ch.group), b.raw.get(ch.group)
        if sa is None or sb is None or ch.field not in sa.values or ch.field not in sb.values:
            continue
        if len(sa) < 2 or len(sb) < 2:
            continue
        t = np.linspace(max(s.start, sa.t[0], sb.t[0]), min(s.end, sa.t[-1], sb.t[-1]), 800)
        va, vb = (
            np.interp(t, x.t, np.unwrap(x.values[ch.field]) if ch.angle else x.values[ch.field])
            for x in (sa, sb)
        )
        diff = va - vb
        sigma = s.sigma.get(name, ch.floor)
        k = int(np.argmax(np.abs(diff)))
        if abs(diff[k]) / sigma > best[0]:
            best = (abs(diff[k]) / sigma, name, float(t[k]), float(diff[k]))
    if not best[1]:
        return "no channel separates them"
    recorded = "recorded here, " if best[1] in s.channels else "not recorded here: "
    return (
        f"{best[1]} ({recorded}they differ by {abs(best[3]):.3g} {CHANNELS[best[1]].unit}, {best[0]:.1f} "
        f"sigma, at {best[2]:.2f} s)"
    )
