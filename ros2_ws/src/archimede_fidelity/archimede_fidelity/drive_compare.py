"""A re-simulated drive against its recording: every channel both have, per segment of the drive.

Channels (CHANNELS): the recorded topics' fields by a name `<group>.<field>`, each with its unit
and the least sigma it can be trusted to (its quantisation or resolution):
  truth.*     /ground_truth/odom: x, y, z, yaw (in the recording's odom frame), pitch, roll, and
              the body twist vx, vy, wz
  odom.*      /odom: the kinematics' wheel odometry (x, y, yaw, vx, wz)
  imu.*       /imu: roll, pitch, body rates wx, wy, wz, specific force ax, ay, az
  joint.*     /joint_states: each steer joint's position, each wheel's velocity, every effort
  command.*   /wheel_commands: what the kinematics sent (bus mode: re-computed by its core)
Each channel's recorded samples are compared with the re-simulation interpolated at their stamps
(angles about z wrapped), over the time both cover. Its sigma is the recording's own noise
(events.noise_sigma: second differences) or its floor, whichever is larger, and at each sample
also what JITTER_S of timing makes of the recorded signal there (a step in a wheel speed recorded
a few milliseconds off is not a 1 rad/s model error).

Segments (what the rover was asked to do, from the recorded wheel commands' twist, else the
commands): straight, turning (a radius under TURN_RADIUS), in place, stopped; and obstacle, over
any of them, while the chassis is tilted more than TILT from where it started (the recorded ground
truth or IMU, else the re-simulation's). Errors per channel and per segment: RMS, largest, mean.

`DriveSetting`/`DriveComparison` are what archimede_fidelity.identify runs its rounds on for a
drive (the same duck type as compare.Setting/Comparison for drops): chi^2 over every channel's
samples by its sigma, fitted from the first recorded moment on (or up to a held-out time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from archimede_description import DRIVE_JOINTS, STEER_JOINTS, WHEELS, load_rover
from archimede_driver import units
from archimede_fidelity.compare import FitResiduals
from archimede_fidelity.drive_log import Drive, Series

TURN_RADIUS = 5.0  # m: a tighter commanded turn is "turning", a wider one "straight"
MOVING = 0.01  # m/s (and rad/s x 1 m): slower is "stopped" (or "in place" when it turns)
TILT = 0.03  # rad of pitch or roll from the start: over an obstacle
MIN_SEGMENT_S = 0.3  # s: shorter runs of a kind join the segment before them
SEGMENT_KINDS = ("straight", "turning", "in place", "stopped", "obstacle")
JITTER_S = 0.005  # s: how well a sample's time is known (stamps, the loop's cycles): half a driver cycle


def _effort_quantum() -> float:
    """One current unit of the drive motors times their torque constant: the resolution of an effort."""
    drive = load_rover().motors.model("drive")
    return units.AMP_PER_CURRENT_UNIT * drive.stall_torque / drive.stall_current



@dataclass(frozen=True)
class Channel:
    group: str  # the Drive's series: ground_truth, odom, imu, joint_states, wheel_commands
    field: str
    unit: str
    floor: float  # the least sigma [unit]
    angle: bool = False  # wrapped at 2 pi (a yaw)


def _channels() -> dict[str, Channel]:
    out = {}
    for f, unit, floor, angle in (
        ("x", "m", 1e-3, False),
        ("y", "m", 1e-3, False),
        ("z", "m", 5e-4, False),
        ("yaw", "rad", 1e-3, True),
        ("pitch", "rad", 1e-3, False),
        ("roll", "rad", 1e-3, False),
        ("vx", "m/s", 5e-3, False),
        ("vy", "m/s", 5e-3, False),
        ("wz", "rad/s", 5e-3, False),
    ):
        out[f"truth.{f}"] = Channel("ground_truth", f, unit, floor, angle)
    for f, unit, floor, angle in (
        ("x", "m", 1e-3, False),
        ("y", "m", 1e-3, False),
        ("yaw", "rad", 1e-3, True),
        ("vx", "m/s", 5e-3, False),
        ("wz", "rad/s", 5e-3, False),
    ):
        out[f"odom.{f}"] = Channel("odom", f, unit, floor, angle)
    for f, unit, floor in (
        ("roll", "rad", 1e-3),
        ("pitch", "rad", 1e-3),
        ("wx", "rad/s", 5e-3),
        ("wy", "rad/s", 5e-3),
        ("wz", "rad/s", 5e-3),
        ("ax", "m/s^2", 0.05),
        ("ay", "m/s^2", 0.05),
        ("az", "m/s^2", 0.05),
    ):
        out[f"imu.{f}"] = Channel("imu", f, unit, floor)
    for j in STEER_JOINTS:
        out[f"joint.{j}.position"] = Channel("joint_states", f"{j}.position", "rad", units.RAD_PER_TICK)
    for j in DRIVE_JOINTS:
        out[f"joint.{j}.velocity"] = Channel("joint_states", f"{j}.velocity", "rad/s",
                                             units.RAD_S_PER_VELOCITY_UNIT)
    effort = _effort_quantum()
    for j in STEER_JOINTS + DRIVE_JOINTS:
        out[f"joint.{j}.effort"] = Channel("joint_states", f"{j}.effort", "N m", effort)
    for w in WHEELS:
        out[f"command.steer_{w}"] = Channel("wheel_commands", f"steer_{w}", "rad", 1e-4)
        out[f"command.rate_{w}"] = Channel("wheel_commands", f"rate_{w}", "rad/s", 1e-3)
    return out


CHANNELS = _channels()


@dataclass(frozen=True)
class Segment:
    kind: str
    start: float
    end: float

    def as_dict(self) -> dict:
        return {"kind": self.kind, "start": self.start, "end": self.end}


def _series(source, group: str) -> Series | None:
    return source.get(group) if isinstance(source, dict) else getattr(source, group)


def commanded_twist(drive: Drive, model, t: np.ndarray) -> np.ndarray:
    """(vx, vy, wz) the rover was asked for at each time: the recorded wheel commands' twist (what
    the kinematics sent), else the commands held for the kinematics' timeout."""
    from archimede_kinematics.odometry import TwistEstimator

    out = np.zeros((t.size, 3))
    wc = drive.wheel_commands
    if wc is not None and len(wc):
        est = TwistEstimator(model)
        fits = np.array(
            [
                [
                    *vars(
                        est.fit(
                            [wc.values[f"steer_{w}"][k] for w in WHEELS],
                            [wc.values[f"rate_{w}"][k] for w in WHEELS],
                        ).twist
                    ).values()
                ]
                for k in range(len(wc))
            ]
        )
        idx = np.clip(np.searchsorted(wc.t, t, side="right") - 1, 0, len(wc) - 1)
        out[:] = fits[idx]
        out[t < wc.t[0]] = 0.0
        return out
    cmd = drive.commands
    if cmd is None or not len(cmd):
        return out
    idx = np.searchsorted(cmd.t, t, side="right") - 1
    ok = (idx >= 0) & (t - cmd.t[np.clip(idx, 0, None)] <= 0.25)
    for j, name in enumerate(("vx", "vy", "wz")):
        out[:, j] = np.where(ok, cmd.values[name][np.clip(idx, 0, None)], 0.0)
    return out


def segments(drive: Drive, model, start: float, end: float, resim_outputs=None) -> list[Segment]:
    """The drive cut into what the rover was asked to do (see the module docstring)."""
    if end <= start:
        return []
    t = np.arange(start, end, 0.02)
    tw = commanded_twist(drive, model, t)
    speed = np.hypot(tw[:, 0], tw[:, 1])
    turn = np.abs(tw[:, 2])
    kinds = np.where(
        speed < MOVING,
        np.where(turn * 1.0 < MOVING, "stopped", "in place"),
        np.where(turn * TURN_RADIUS > speed, "turning", "straight"),
    ).astype(object)
    tilt_source = next((s for s in (drive.ground_truth, drive.imu) if s is not None and len(s)), None)
    if tilt_source is None and resim_outputs:
        tilt_source = resim_outputs.get("ground_truth")
    if tilt_source is not None and len(tilt_source):
        pitch = np.interp(t, tilt_source.t, tilt_source.values["pitch"])
        roll = np.interp(t, tilt_source.t, tilt_source.values["roll"])
        tilted = np.maximum(np.abs(pitch - pitch[0]), np.abs(roll - roll[0])) > TILT
        kinds[tilted] = "obstacle"
    runs = []
    k0 = 0
    for k in range(1, t.size + 1):
        if k == t.size or kinds[k] != kinds[k0]:
            runs.append([kinds[k0], float(t[k0]), float(t[k]) if k < t.size else float(end)])
            k0 = k
    merged: list[list] = []
    for run in runs:
        if merged and (run[2] - run[1] < MIN_SEGMENT_S or merged[-1][0] == run[0]):
            merged[-1][2] = run[2]
        else:
            merged.append(run)
    if len(merged) > 1 and merged[0][2] - merged[0][1] < MIN_SEGMENT_S:
        merged[1][1] = merged[0][1]
        merged.pop(0)
    return [Segment(*m) for m in merged]


def _stats(r: np.ndarray) -> dict:
    if not r.size:
        return {"samples": 0, "rms": None, "max_abs": None, "mean": None}
    return {
        "samples": int(r.size),
        "rms": float(np.sqrt(np.mean(r**2))),
        "max_abs": float(np.max(np.abs(r))),
        "mean": float(np.mean(r)),
    }


@dataclass(frozen=True)
class DriveSetting:
    """What stays fixed over a comparison or a diagnosis of one drive: the channels, each one's
    sigma, its recorded samples in the window (times, values, per-sample sigma), the segments."""

    drive: Drive
    channels: list[str]
    sigma: dict[str, float]
    segments: list[Segment]
    start: float
    end: float
    holdout_from: float | None = None
    floor: float | None = None  # no calibration drives: the noise is the floor
    samples: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict)

    def compare_run(self, _t, outputs) -> DriveComparison:
        return compare_drive(self, outputs)

    def locate(self, comp: DriveComparison):
        from archimede_fidelity.drive_locate import locate_drive

        return locate_drive(comp)

    def separating(self, a: DriveComparison, b: DriveComparison) -> str:
        from archimede_fidelity.drive_locate import separating

        return separating(a, b)


@dataclass
class DriveComparison(FitResiduals):
    setting: DriveSetting
    chi2: float
    n: int
    times: dict[str, np.ndarray]  # channel -> recorded sample times compared
    residuals: dict[str, np.ndarray]  # channel -> re-simulated less recorded, at those times
    raw: dict = field(default_factory=dict)  # the re-simulation's outputs
    holdout_chi2: float | None = None
    holdout_n: int = 0
    shift: float = 0.0  # no time shift is fitted for a drive (identify.Trial records one)
    sigmas: dict[str, np.ndarray] = field(default_factory=dict)  # channel -> each sample's sigma

    def sample_times(self, ch: str) -> np.ndarray:
        return self.times[ch]

    @property
    def fit_start(self) -> float:
        return self.setting.start

    def rms_text(self, ch: str) -> str:
        return f"{ch} {self.rms(ch):.3g} {CHANNELS[ch].unit}"

    def phase_errors(self) -> list[dict]:
        """Per segment: its share of chi^2 and each channel's RMS and mean there."""
        s = self.setting
        total = (
            sum(float(np.sum((self.residuals[c][self.fitted_mask(c)] / s.sigma[c]) ** 2)) for c in s.channels)
            or 1.0
        )
        rows = []
        for seg in s.segments:
            row = {
                "phase": seg.kind,
                "start": seg.start,
                "end": seg.end,
                "share": 0.0,
                "fitted": True,
                "channels": {},
            }
            for c in s.channels:
                t = self.times[c]
                m = (t >= seg.start) & (t < seg.end) & self.fitted_mask(c)
                r = self.residuals[c][m]
                row["share"] += float(np.sum((r / s.sigma[c]) ** 2)) / total
                row["channels"][c] = _stats(r)
            rows.append(row)
        return rows

    def errors(self) -> dict:
        """Per channel: unit, sigma, RMS, largest and mean difference overall and per segment kind."""
        s = self.setting
        out = {}
        for c in s.channels:
            t, r = self.times[c], self.residuals[c]
            per = {}
            for kind in SEGMENT_KINDS:
                m = np.zeros(t.size, bool)
                for seg in s.segments:
                    if seg.kind == kind:
                        m |= (t >= seg.start) & (t < seg.end)
                if m.any():
                    per[kind] = _stats(r[m])
            out[c] = {"unit": CHANNELS[c].unit, "sigma": s.sigma[c], **_stats(r), "segments": per}
        return out

    def summary(self) -> dict:
        s = self.setting
        return {
            "chi2": self.chi2,
            "samples": self.n,
            "reduced_chi2": self.reduced,
            "shift": 0.0,
            "rms": {c: self.rms(c) for c in s.channels},
            "holdout_chi2": self.holdout_chi2,
            "holdout_rms": {c: self.holdout_rms(c) for c in s.channels},
            "holdout_samples": self.holdout_n,
        }


def available(drive: Drive, outputs, wanted=None) -> list[str]:
    """The channels both the recording and the re-simulation have (all, or those in `wanted`)."""
    names = []
    for name, ch in CHANNELS.items():
        if wanted is not None and name not in wanted and not any(name.startswith(w + ".") for w in wanted):
            continue
        rec, sim = _series(drive, ch.group), _series(outputs, ch.group)
        if rec is None or sim is None or ch.field not in rec.values or ch.field not in sim.values:
            continue
        if np.isfinite(rec.values[ch.field]).sum() >= 3 and len(sim) >= 2:
            names.append(name)
    return names


def _timing_range(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """At each sample, what a timing error of JITTER_S can make of the signal: how far it moves to
    its neighbours, scaled by JITTER_S over the sampling interval (a smooth signal's slope times
    the error; a step between two samples counts at both)."""
    from scipy.ndimage import maximum_filter1d, minimum_filter1d

    if t.size < 3:
        return np.zeros(t.size)
    dt = float(np.median(np.diff(t))) or 1e-3
    spread = maximum_filter1d(y, 3, mode="nearest") - minimum_filter1d(y, 3, mode="nearest")
    return spread * min(1.0, JITTER_S / dt)


def setting_for_drive(
    drive: Drive,
    outputs,
    model,
    *,
    start: float,
    end: float,
    channels=None,
    exclude=(),
    holdout_from: float | None = None,
) -> DriveSetting:
    """The fixed part: the channels both have (all, those in `channels`, less groups in `exclude`),
    each one's sigma and samples, the segments."""
    from archimede_fidelity.events import noise_sigma

    names = [c for c in available(drive, outputs, channels) if c.split(".")[0] not in exclude]
    sigma, samples = {}, {}
    for c in names:
        ch = CHANNELS[c]
        rec = _series(drive, ch.group)
        v = rec.values[ch.field]
        ok = np.isfinite(v)
        t, y = rec.t[ok], (np.unwrap(v[ok]) if ch.angle else v[ok])
        measured = noise_sigma(t, y) if t.size >= 8 else 0.0
        sigma[c] = max(measured, ch.floor)
        m = (t >= start) & (t <= end)
        samples[c] = (t[m], v[ok][m], np.hypot(sigma[c], 0.5 * _timing_range(t, y))[m])
    return DriveSetting(
        drive,
        names,
        sigma,
        segments(drive, model, start, end, outputs),
        start,
        end,
        holdout_from,
        samples=samples,
    )


def compare_drive(setting: DriveSetting, outputs) -> DriveComparison:
    """The re-simulation's outputs against the recording over the setting's channels."""
    chi2, n, hchi2, hn = 0.0, 0, 0.0, 0
    times, residuals, sigmas = {}, {}, {}
    for c in setting.channels:
        ch = CHANNELS[c]
        sim = _series(outputs, ch.group)
        t_all, y_all, sig_all = setting.samples[c]
        sv = sim.values[ch.field] if sim is not None and ch.field in sim.values else np.array([])
        sok = np.isfinite(sv)
        st, sv = sim.t[sok] if sv.size else sv, sv[sok]
        if st.size < 2:
            raise FloatingPointError(f"the re-simulation has no {c}")
        m = (t_all >= st[0]) & (t_all <= st[-1])
        t, y, sig = t_all[m], y_all[m], sig_all[m]
        if ch.angle:
            r = np.remainder(np.interp(t, st, np.unwrap(sv)) - y + math.pi, 2 * math.pi) - math.pi
        else:
            r = np.interp(t, st, sv) - y
        if not np.all(np.isfinite(r)):
            raise FloatingPointError(f"the re-simulation's {c} is not finite")
        times[c], residuals[c], sigmas[c] = t, r, sig
        z2 = (r / sig) ** 2
        fit = t >= setting.start
        if setting.holdout_from is not None:
            held = t >= setting.holdout_from
            hchi2 += float(np.sum(z2[held]))
            hn += int(held.sum())
            fit &= ~held
        chi2 += float(np.sum(z2[fit]))
        n += int(fit.sum())
    return DriveComparison(
        setting, chi2, n, times, residuals, outputs, hchi2 if setting.holdout_from is not None else None, hn,
        sigmas=sigmas,
    )
