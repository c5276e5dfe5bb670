"""A drop recording: a table of named channels over time, and the scenario it was made in.

Why a scenario beside the numbers: a recording alone does not say how the drop was set up (the
attitude and height it was released from, within what tolerance), how noisy each channel is, or
in which conventions its numbers are; the fidelity tool needs all of them to tell a set-up
difference from missing physics. The format is in docs/fidelity.md:

  recording  CSV, header `time` then any of CHANNELS (SI: s, m above the ground, rad REP 103),
             one row per sample, time increasing; the experiment's `Time,Amplitude,Smoothed`
             left-pin CSV is read as the channel left_pin_z (its Smoothed column, as every other
             command reads it).
  scenario   JSON (`<recording>.scenario.json` beside it, or given): format, attitude, initial
             conditions with tolerances, noise per channel, sample rate, conventions.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# recording channel -> the simulator's channel of the same quantity (archimede_sim.studies.scenarios)
CHANNELS = {"left_pin_z": "Bl_z", "right_pin_z": "Br_z", "G_z": "G_z", "pitch": "pitch", "roll": "roll"}
HEIGHTS = ("left_pin_z", "right_pin_z", "G_z")
LEGACY_HEADER = ("Time", "Amplitude", "Smoothed")
SCENARIO_FORMAT = "archimede-drop-scenario/1"
CONVENTIONS = {
    "time": "s",
    "heights": "m, up, above the ground",
    "angles": "rad, REP 103 (pitch nose down +)",
}
# Set-up tolerance of the release when a scenario does not give one: a hand-set release height is
# good to about 1.5 mm, an attitude set by eye on a level to about 0.3 degrees.
DEFAULT_TOLERANCE = {"G_z": 1.5e-3, "pitch": 5e-3, "roll": 5e-3}
MAX_BYTES = 50_000_000  # a drop at 10 kHz for a minute is a few MB: anything larger is not a drop
MIN_SAMPLES = 20


class RecordingError(ValueError):
    """A recording or scenario that cannot be used; the message names the file and what is wrong."""


@dataclass(frozen=True)
class Scenario:
    attitude: str = "horizontal"
    initial: dict[str, tuple[float, float]] = field(default_factory=dict)  # name -> (value, tolerance)
    noise: dict[str, float] = field(default_factory=dict)  # channel -> sigma (SI)
    sample_rate: float | None = None
    source: str = ""

    def initial_values(self) -> dict[str, float]:
        from archimede_sim.studies.scenarios import DROP_ATTITUDES

        z, chi, psi = DROP_ATTITUDES[self.attitude]
        out = {"G_z": z, "pitch": -chi, "roll": psi}
        out.update({k: v for k, (v, _) in self.initial.items()})
        return out

    def tolerance(self, name: str) -> float:
        if name in self.initial:
            return self.initial[name][1]
        return DEFAULT_TOLERANCE["G_z" if name in HEIGHTS else name]

    def as_dict(self) -> dict:
        return {
            "format": SCENARIO_FORMAT,
            "attitude": self.attitude,
            "initial": {k: [v, tol] for k, (v, tol) in self.initial.items()},
            "noise": dict(self.noise),
            "sample_rate": self.sample_rate,
            "conventions": dict(CONVENTIONS),
        }


@dataclass(frozen=True)
class Recording:
    t: np.ndarray
    channels: dict[str, np.ndarray]
    scenario: Scenario
    source: str = ""

    @property
    def frame(self) -> float:
        return float(np.median(np.diff(self.t)))

    def primary(self) -> str:
        """The channel findings are told on: the left pin when there is one (the paper's), else the
        first height, else the first channel."""
        for name in ("left_pin_z", *HEIGHTS, *CHANNELS):
            if name in self.channels:
                return name
        raise RecordingError("a recording without channels")


def _finite_number(value, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise RecordingError(f"{what}: must be a finite number, got {value!r}")
    return float(value)


def _read_text(path: Path, what: str) -> str:
    if path.is_dir():
        raise RecordingError(f"{what} {path}: is a directory, not a file")
    try:
        size = path.stat().st_size
        if size > MAX_BYTES:
            raise RecordingError(f"{what} {path}: {size} bytes, more than a drop recording's {MAX_BYTES}")
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise RecordingError(f"{what} {path}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise RecordingError(f"cannot read {what} {path}: {exc.strerror}") from None


def parse_scenario(data, source: str = "") -> Scenario:
    """A scenario from its JSON data, every field checked (unknown ones are an error: a typo must
    not silently fall back to a default)."""
    from archimede_sim.studies.scenarios import DROP_ATTITUDES

    where = source or "scenario"
    if not isinstance(data, dict):
        raise RecordingError(f"{where}: must be a JSON object, got {type(data).__name__}")
    known = {"format", "attitude", "initial", "noise", "sample_rate", "conventions"}
    extra = sorted(set(data) - known)
    if extra:
        raise RecordingError(f"{where}: unknown field {extra[0]!r}; known: {', '.join(sorted(known))}")
    if data.get("format", SCENARIO_FORMAT) != SCENARIO_FORMAT:
        raise RecordingError(f"{where}: format must be {SCENARIO_FORMAT!r}, got {data.get('format')!r}")
    attitude = data.get("attitude", "horizontal")
    if attitude not in DROP_ATTITUDES:
        raise RecordingError(f"{where}: attitude must be one of {list(DROP_ATTITUDES)}, got {attitude!r}")
    initial = {}
    for name, pair in (data.get("initial") or {}).items():
        if name not in DEFAULT_TOLERANCE:
            raise RecordingError(f"{where}: initial.{name}: unknown; known: {', '.join(DEFAULT_TOLERANCE)}")
        if not isinstance(pair, list) or len(pair) != 2:
            raise RecordingError(f"{where}: initial.{name} must be [value, tolerance], got {pair!r}")
        value = _finite_number(pair[0], f"{where}: initial.{name} value")
        tol = _finite_number(pair[1], f"{where}: initial.{name} tolerance")
        if tol <= 0:
            raise RecordingError(f"{where}: initial.{name} tolerance must be positive, got {tol}")
        initial[name] = (value, tol)
    noise = {}
    for name, sigma in (data.get("noise") or {}).items():
        if name not in CHANNELS:
            raise RecordingError(f"{where}: noise.{name}: unknown channel; known: {', '.join(CHANNELS)}")
        sigma = _finite_number(sigma, f"{where}: noise.{name}")
        if sigma <= 0:
            raise RecordingError(f"{where}: noise.{name} must be positive, got {sigma}")
        noise[name] = sigma
    rate = data.get("sample_rate")
    if rate is not None:
        rate = _finite_number(rate, f"{where}: sample_rate")
        if rate <= 0:
            raise RecordingError(f"{where}: sample_rate must be positive, got {rate}")
    conventions = data.get("conventions") or {}
    if not isinstance(conventions, dict):
        raise RecordingError(f"{where}: conventions must be an object")
    for key, value in conventions.items():
        if CONVENTIONS.get(key) != value:
            raise RecordingError(
                f"{where}: conventions.{key} = {value!r}; this tool reads only "
                f"{CONVENTIONS.get(key, 'nothing under that name')!r} (convert the data)"
            )
    return Scenario(attitude, initial, noise, rate, source)


def load_scenario(path: Path) -> Scenario:
    text = _read_text(path, "scenario")
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise RecordingError(f"scenario {path}: not JSON ({exc})") from None
    return parse_scenario(data, str(path))


def scenario_path(recording: Path) -> Path:
    return recording.with_name(recording.stem + ".scenario.json")


def parse_table(text: str, source: str = "recording") -> tuple[np.ndarray, dict[str, np.ndarray], bool]:
    """(t, channels, legacy) from the CSV text; legacy when it is the experiment's left-pin format."""
    rows = [r for r in csv.reader(io.StringIO(text)) if r]
    if not rows:
        raise RecordingError(f"{source}: empty")
    header = [h.strip() for h in rows[0]]
    legacy = tuple(header) == LEGACY_HEADER
    if legacy:
        names, columns = ["left_pin_z"], [2]  # Smoothed, as `sim drop --reference` reads it
    else:
        if not header or header[0] != "time":
            raise RecordingError(
                f"{source}: the header must start with 'time' (or be "
                f"{','.join(LEGACY_HEADER)}), got {','.join(header)[:80]!r}"
            )
        names = header[1:]
        unknown = [n for n in names if n not in CHANNELS]
        if unknown:
            raise RecordingError(
                f"{source}: unknown channel {unknown[0][:40]!r}; known: {', '.join(CHANNELS)}"
            )
        if len(set(names)) != len(names) or not names:
            raise RecordingError(f"{source}: needs at least one channel, each once")
        columns = list(range(1, len(header)))
    values = np.empty((len(rows) - 1, len(header)))
    for number, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise RecordingError(f"{source}: line {number}: expected {len(header)} values, got {len(row)}")
        for k, cell in enumerate(row):
            try:
                v = float(cell)
            except ValueError:
                raise RecordingError(f"{source}: line {number}: not a number: {cell[:40]!r}") from None
            if not math.isfinite(v):
                raise RecordingError(f"{source}: line {number}: non-finite value {cell[:40]!r}")
            values[number - 2, k] = v
    if values.shape[0] < MIN_SAMPLES:
        raise RecordingError(f"{source}: needs at least {MIN_SAMPLES} samples, got {values.shape[0]}")
    t = values[:, 0]
    if np.any(np.diff(t) <= 0):
        bad = int(np.nonzero(np.diff(t) <= 0)[0][0]) + 3
        raise RecordingError(f"{source}: line {bad}: time must increase")
    return t, {n: values[:, c].copy() for n, c in zip(names, columns, strict=True)}, legacy


def load_recording(path: Path, scenario: Path | None = None) -> Recording:
    """The recording at `path` with its scenario (given, or beside it, or the defaults for the
    horizontal Table 2 drop when there is none)."""
    path = Path(path)
    t, channels, _ = parse_table(_read_text(path, "recording"), str(path))
    side = scenario if scenario is not None else scenario_path(path)
    scen = (
        load_scenario(Path(side))
        if scenario is not None or Path(side).is_file()
        else Scenario(source="default")
    )
    if scen.sample_rate is not None:
        measured = 1.0 / float(np.median(np.diff(t)))
        if abs(measured / scen.sample_rate - 1.0) > 0.05:
            raise RecordingError(f"{path}: its samples come at {measured:.1f} per second, its scenario says "
                                 f"{scen.sample_rate:g} (sample_rate)")
    return Recording(t, channels, scen, str(path))


def table_text(t, channels: dict[str, np.ndarray]) -> str:
    names = list(channels)
    lines = [",".join(["time", *names])]
    for k in range(len(t)):
        lines.append(",".join([f"{t[k]:.6f}", *(f"{channels[n][k]:.7g}" for n in names)]))
    return "\n".join(lines) + "\n"


def write_recording(path: Path, rec: Recording) -> None:
    """The recording and its scenario beside it (each written whole, then moved into place)."""
    from archimede_description.outputs import write_text

    write_text(Path(path), table_text(rec.t, rec.channels))
    write_text(scenario_path(Path(path)), json.dumps(rec.scenario.as_dict(), indent=2) + "\n")
