"""Terrain as an elevation grid: the ground the wheels touch (paper Section 2.2.3).

A terrain is a regular grid of heights in the world frame (REP 103: x forward, y left, z up),
read bilinearly. Why a grid and nothing richer: the contact search needs a height and a normal
at thousands of points per second, and a grid answers both in constant time from plain arrays
that compiled code can read directly (`origin`, `spacing`, `heights`).

Outside the grid the height is clamped to the edge: a query point is first moved to the nearest
point of the grid's rectangle, so the terrain continues as a flat plateau at each edge's height
(and the normal there has no component across that edge). A small grid around an obstacle is
therefore a complete, infinite terrain.

Files are JSON, in one of two forms (both fail naming the field when wrong, see `load_terrain`):

- explicit grid: {"type": "grid", "origin": [x0, y0], "spacing": [dx, dy],
  "heights": [[z(x0, y0), z(x0 + dx, y0), ...], ...]}  (row j holds y = y0 + j dy);
- control points interpolated onto a grid: {"type": "control_points", "points": [[x, y, z], ...],
  "spacing": [dx, dy], "bounds": [x_min, x_max, y_min, y_max], "method": "linear" | "cubic" |
  "thin_plate"}. "linear" and "cubic" use scipy's griddata and need the points' convex hull to
  cover the bounds; "thin_plate" is a thin-plate-spline RBF, which also extrapolates.

Both forms accept an optional "name" and "description" (strings); any other key is an error.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from archimede_description.inputs import InputFileError, load_json, shown

PACKAGE = "archimede_sim"
TERRAIN_TYPES = ("grid", "control_points")
INTERPOLATION_METHODS = ("linear", "cubic", "thin_plate")
# Shipped files store heights rounded to this many decimals of a metre (1 um): far below any
# contact penetration that matters, and it keeps the files small and byte-reproducible.
STORED_DECIMALS = 6
# Bounds of what a terrain file may ask for. Coordinates and heights beyond 1000 km are a units
# mistake (and would cost the contact its sub-micrometre resolution); a grid beyond 4 million nodes
# (32 MB) or a thin-plate fit of more than 2,000 points (its solve grows with the cube) is not a
# terrain this simulator can step in real time. Each is refused naming the field.
MAX_EXTENT = 1e6  # m
MAX_NODES = 4_000_000
MAX_THIN_PLATE_POINTS = 2_000


class TerrainError(ValueError):
    """A terrain file or value is wrong; the message starts with the offending field."""

    def __init__(self, field: str, reason: str):
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}" if field else reason)


@dataclass(frozen=True)
class Terrain:
    """A bilinear elevation grid. heights[j, i] is z at (x0 + i dx, y0 + j dy)."""

    origin: tuple[float, float]
    spacing: tuple[float, float]
    heights: np.ndarray
    name: str = ""

    def __post_init__(self) -> None:
        origin = _pair("origin", self.origin)
        spacing = _pair("spacing", self.spacing)
        for axis, value in zip("xy", spacing, strict=True):
            if value <= 0.0:
                raise TerrainError("spacing", f"d{axis} must be positive, got {value}")
        heights = np.array(self.heights, dtype=np.float64, order="C", copy=True)
        if heights.ndim != 2 or heights.shape[0] < 2 or heights.shape[1] < 2:
            raise TerrainError("heights", f"must be a 2-D grid of at least 2 x 2, got shape {heights.shape}")
        if heights.size > MAX_NODES:
            raise TerrainError("heights", f"at most {MAX_NODES} nodes, got {heights.shape}")
        bad = np.argwhere(~np.isfinite(heights))
        if bad.size:
            j, i = bad[0]
            raise TerrainError(f"heights[{j}][{i}]", f"must be finite, got {heights[j, i]}")
        far = np.argwhere(np.abs(heights) > MAX_EXTENT)
        if far.size:
            j, i = far[0]
            raise TerrainError(f"heights[{j}][{i}]",
                               f"must be within +-{MAX_EXTENT:g} m, got {heights[j, i]}")
        ny, nx = heights.shape
        for axis, start, step, n in (("x", origin[0], spacing[0], nx), ("y", origin[1], spacing[1], ny)):
            if abs(start + (n - 1) * step) > MAX_EXTENT:
                raise TerrainError("spacing", f"the grid reaches {axis} = {start + (n - 1) * step:g} m, "
                                   f"beyond +-{MAX_EXTENT:g} m")
        heights.setflags(write=False)
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "spacing", spacing)
        object.__setattr__(self, "heights", heights)

    @classmethod
    def flat(cls, z: float = 0.0, half_size: float = 10.0) -> Terrain:
        """Level ground at height z (a 2 x 2 grid; clamping makes it extend without bound)."""
        if not half_size > 0.0:
            raise TerrainError("half_size", f"must be positive, got {half_size}")
        size = 2.0 * half_size
        return cls((-half_size, -half_size), (size, size), np.full((2, 2), float(z)), name="flat")

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx)."""
        return self.heights.shape

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the grid's nodes [m]."""
        ny, nx = self.heights.shape
        (x0, y0), (dx, dy) = self.origin, self.spacing
        return (x0, x0 + (nx - 1) * dx, y0, y0 + (ny - 1) * dy)

    def _cell(self, x, y):
        """Cell indices and local coordinates in [0, 1] of (clamped) query points, plus clamp masks."""
        ny, nx = self.heights.shape
        (x0, y0), (dx, dy) = self.origin, self.spacing
        u = (np.asarray(x, dtype=np.float64) - x0) / dx
        v = (np.asarray(y, dtype=np.float64) - y0) / dy
        inside_u = (u >= 0.0) & (u <= nx - 1)
        inside_v = (v >= 0.0) & (v <= ny - 1)
        u = np.clip(u, 0.0, nx - 1)
        v = np.clip(v, 0.0, ny - 1)
        i = np.minimum(np.floor(u).astype(np.intp), nx - 2)
        j = np.minimum(np.floor(v).astype(np.intp), ny - 2)
        return i, j, u - i, v - j, inside_u, inside_v

    def height(self, x, y):
        """z [m] at world (x, y), bilinear inside the grid, edge-clamped outside; broadcasts."""
        i, j, s, t, _, _ = self._cell(x, y)
        z = self.heights
        return ((1 - s) * (1 - t) * z[j, i] + s * (1 - t) * z[j, i + 1]
                + (1 - s) * t * z[j + 1, i] + s * t * z[j + 1, i + 1])

    def gradient(self, x, y):
        """(dz/dx, dz/dy) of the bilinear surface; zero across an edge where the point is clamped."""
        i, j, s, t, inside_u, inside_v = self._cell(x, y)
        z = self.heights
        dx, dy = self.spacing
        gx = ((1 - t) * (z[j, i + 1] - z[j, i]) + t * (z[j + 1, i + 1] - z[j + 1, i])) / dx
        gy = ((1 - s) * (z[j + 1, i] - z[j, i]) + s * (z[j + 1, i + 1] - z[j, i + 1])) / dy
        return np.where(inside_u, gx, 0.0), np.where(inside_v, gy, 0.0)

    def normal(self, x, y):
        """Unit upward surface normal at (x, y), shape broadcast(x, y).shape + (3,)."""
        gx, gy = self.gradient(x, y)
        n = np.stack(np.broadcast_arrays(-gx, -gy, np.ones_like(gx)), axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def to_dict(self) -> dict:
        """The explicit-grid JSON form, heights rounded to STORED_DECIMALS."""
        data = {"type": "grid"}
        if self.name:
            data["name"] = self.name
        data["origin"] = [_rounded(v) for v in self.origin]
        data["spacing"] = [_rounded(v) for v in self.spacing]
        data["heights"] = [[_rounded(v) for v in row] for row in self.heights]
        return data


def _rounded(value: float) -> float:
    r = round(float(value), STORED_DECIMALS)
    return 0.0 if r == 0.0 else r  # no "-0.0" in files


def _number(field: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise TerrainError(field, f"must be a number, got {shown(value)}")
    try:
        number = float(value)
    except OverflowError:  # an integer of hundreds of digits
        number = math.inf
    if not math.isfinite(number):
        raise TerrainError(field, f"must be finite, got {shown(value)}")
    if abs(number) > MAX_EXTENT:
        raise TerrainError(field, f"must be within +-{MAX_EXTENT:g} m, got {shown(value)}")
    return number


def _pair(field: str, value) -> tuple[float, float]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 2:
        raise TerrainError(field, f"must be a pair [x, y], got {shown(value)}")
    return (_number(f"{field}[0]", value[0]), _number(f"{field}[1]", value[1]))


def _check_keys(data: dict, required: tuple[str, ...], optional: tuple[str, ...]) -> None:
    for key in data:
        if key not in required + optional:
            raise TerrainError(key if len(key) <= 60 else shown(key),
                               f"unknown key (expected {list(required + optional)})")
    for key in required:
        if key not in data:
            raise TerrainError(key, "missing")
    for key in ("name", "description"):
        if key in data and not isinstance(data[key], str):
            raise TerrainError(key, f"must be a string, got {shown(data[key])}")


def _grid_from_dict(data: dict) -> Terrain:
    _check_keys(data, ("type", "origin", "spacing", "heights"), ("name", "description"))
    rows = data["heights"]
    if not isinstance(rows, list) or len(rows) < 2:
        raise TerrainError("heights", "must be a list of at least 2 rows")
    width = None
    values = []
    for j, row in enumerate(rows):
        if not isinstance(row, list):
            raise TerrainError(f"heights[{j}]", f"must be a list of numbers, got {type(row).__name__}")
        if width is None:
            width = len(row)
            if width < 2:
                raise TerrainError("heights[0]", f"row has {width} values, expected at least 2")
        elif len(row) != width:
            raise TerrainError(f"heights[{j}]", f"row has {len(row)} values, expected {width}")
        values.append([_number(f"heights[{j}][{i}]", z) for i, z in enumerate(row)])
    return Terrain(data["origin"], data["spacing"], np.array(values), name=data.get("name", ""))


def _control_points_from_dict(data: dict) -> Terrain:
    _check_keys(data, ("type", "points", "spacing", "bounds", "method"), ("name", "description"))
    method = data["method"]
    if method not in INTERPOLATION_METHODS:
        raise TerrainError("method", f"must be one of {list(INTERPOLATION_METHODS)}, got {shown(method)}")
    points = data["points"]
    if not isinstance(points, list) or len(points) < 3:
        raise TerrainError("points", "must be a list of at least 3 [x, y, z] points")
    if method == "thin_plate" and len(points) > MAX_THIN_PLATE_POINTS:
        raise TerrainError("points", f"at most {MAX_THIN_PLATE_POINTS} for method 'thin_plate', got "
                           f"{len(points)} (use 'linear' or 'cubic')")
    xyz = []
    for k, p in enumerate(points):
        if not isinstance(p, list) or len(p) != 3:
            raise TerrainError(f"points[{k}]", f"must be [x, y, z], got {shown(p)}")
        xyz.append([_number(f"points[{k}][{c}]", p[c]) for c in range(3)])
    xyz = np.array(xyz)
    dx, dy = _pair("spacing", data["spacing"])
    bounds = data["bounds"]
    if not isinstance(bounds, list) or len(bounds) != 4:
        raise TerrainError("bounds", f"must be [x_min, x_max, y_min, y_max], got {shown(bounds)}")
    x_min, x_max, y_min, y_max = (_number(f"bounds[{k}]", b) for k, b in enumerate(bounds))
    axes = []
    for k, (lo, hi, step) in enumerate(((x_min, x_max, dx), (y_min, y_max, dy))):
        if step <= 0.0:
            raise TerrainError(f"spacing[{k}]", f"must be positive, got {step}")
        if hi <= lo:
            raise TerrainError(f"bounds[{2 * k + 1}]", f"must exceed bounds[{2 * k}] ({lo}), got {hi}")
        cells = (hi - lo) / step
        if cells > MAX_NODES:
            raise TerrainError(f"spacing[{k}]", f"{step:g} makes {cells:.3g} cells across the bounds, more "
                               f"than a grid of {MAX_NODES} nodes may have")
        if abs(cells - round(cells)) > 1e-6 * max(1.0, cells):
            raise TerrainError(f"spacing[{k}]", f"{step} does not divide the bounds' range {hi - lo}")
        axes.append(lo + step * np.arange(round(cells) + 1))
    if axes[0].size * axes[1].size > MAX_NODES:
        raise TerrainError("spacing", f"the grid would have {axes[0].size} x {axes[1].size} nodes, more than "
                           f"{MAX_NODES}")
    gx, gy = np.meshgrid(axes[0], axes[1])
    if method == "thin_plate":
        from scipy.interpolate import RBFInterpolator

        heights = RBFInterpolator(xyz[:, :2], xyz[:, 2], kernel="thin_plate_spline")(
            np.column_stack([gx.ravel(), gy.ravel()])).reshape(gx.shape)
    else:
        from scipy.interpolate import griddata

        heights = griddata(xyz[:, :2], xyz[:, 2], (gx, gy), method=method)
        missing = np.argwhere(~np.isfinite(heights))
        if missing.size:
            j, i = missing[0]
            raise TerrainError("bounds", f"grid node ({gx[j, i]:.6g}, {gy[j, i]:.6g}) lies outside the "
                               "control points' convex hull: add points covering the bounds' corners "
                               "or use method 'thin_plate'")
    return Terrain((x_min, y_min), (dx, dy), heights, name=data.get("name", ""))


def terrain_from_dict(data) -> Terrain:
    """Build a Terrain from a parsed JSON document of either form."""
    if not isinstance(data, dict):
        raise TerrainError("", f"a terrain must be a JSON object, got {type(data).__name__}")
    kind = data.get("type")
    if kind == "grid":
        return _grid_from_dict(data)
    if kind == "control_points":
        return _control_points_from_dict(data)
    if kind is None:
        raise TerrainError("type", f"missing (one of {list(TERRAIN_TYPES)})")
    raise TerrainError("type", f"must be one of {list(TERRAIN_TYPES)}, got {shown(kind)}")


def load_terrain(path: str | os.PathLike) -> Terrain:
    """Read and validate a terrain JSON file; TerrainError names the file and the field."""
    p = Path(path)
    try:
        data = load_json(p, "terrain file")
    except InputFileError as exc:
        raise TerrainError("", str(exc)) from None
    try:
        return terrain_from_dict(data)
    except TerrainError as exc:
        raise TerrainError(exc.field, f"{exc.reason} (in {p})") from None


def dumps_terrain(terrain: Terrain, description: str = "") -> str:
    """Deterministic JSON text of a terrain (one grid row per line, so diffs stay readable)."""
    data = terrain.to_dict()
    rows = data.pop("heights")
    head = {"type": data.pop("type")}
    if "name" in data:
        head["name"] = data.pop("name")
    if description:
        head["description"] = description
    head.update(data)
    text = json.dumps(head, indent=1)
    body = ",\n".join("  " + json.dumps(row, separators=(",", ":")) for row in rows)
    return f'{text[:-2]},\n "heights": [\n{body}\n ]\n}}\n'


# ---------------------------------------------------------------- shipped terrains
#
# The paper's obstacle (Section 3.2, case 2): "a trapezoid of height 0.1 m, width 0.3 m and a slope
# angle of 20 degrees with sharp edges", "in front of the right bogie". A trapezoid's width with
# 20 degree flanks rising 0.1 m cannot be its base (the flanks alone span 2 x 0.275 m), so the
# 0.3 m is read as the flat top, measured along x (the driving direction): base 0.849 m. Across
# the track it is a block with vertical sides, 0.3 m wide, centred on the right wheels' line
# y = -track/2, so the right wheels climb it and the left wheels stay on the flat ground. Its
# leading foot is OBSTACLE_FOOT_X ahead of the rover's start (base_link at the origin facing +x),
# leaving the front right wheel about 0.44 m of level run-up.

OBSTACLE_HEIGHT = 0.1              # m, paper Section 3.2
OBSTACLE_TOP_LENGTH = 0.3          # m, the paper's "width", read as the flat top along x
OBSTACLE_SLOPE = math.radians(20)  # rad, flank angle
OBSTACLE_LATERAL_WIDTH = 0.3       # m, across the track, centred on the right wheels
OBSTACLE_FOOT_X = 0.8              # m, x of the leading foot
OBSTACLE_DX = 0.005                # m, grid spacing along x (flank kinks within 5 mm)
OBSTACLE_DY = 0.01                 # m, grid spacing across (side walls one cell wide)

RAMP_ANGLE = math.radians(10)      # rad
RAMP_START_X = 1.0                 # m, where the slope begins
RAMP_RISE = 0.3                    # m, height of the plateau at its top


def trapezoid_obstacle(track: float) -> Terrain:
    """The paper's obstacle in front of the right wheels of a rover with this track [m]."""
    run = OBSTACLE_HEIGHT / math.tan(OBSTACLE_SLOPE)
    x_top0 = OBSTACLE_FOOT_X + run
    x_top1 = x_top0 + OBSTACLE_TOP_LENGTH
    x_end = x_top1 + run
    y_centre = -track / 2.0
    y_lo, y_hi = y_centre - OBSTACLE_LATERAL_WIDTH / 2, y_centre + OBSTACLE_LATERAL_WIDTH / 2
    # Grid nodes: one cell of flat margin before and after; the side walls sit on nodes.
    x0 = OBSTACLE_FOOT_X - OBSTACLE_DX
    nx = math.ceil((x_end - x0) / OBSTACLE_DX) + 2
    y0 = y_lo - OBSTACLE_DY
    ny = round(OBSTACLE_LATERAL_WIDTH / OBSTACLE_DY) + 3
    x = x0 + OBSTACLE_DX * np.arange(nx)
    y = y0 + OBSTACLE_DY * np.arange(ny)
    profile = np.clip(np.minimum((x - OBSTACLE_FOOT_X), (x_end - x)) * math.tan(OBSTACLE_SLOPE),
                      0.0, OBSTACLE_HEIGHT)
    across = (y >= y_lo - 1e-9) & (y <= y_hi + 1e-9)
    heights = np.where(across[:, None], profile[None, :], 0.0)
    return Terrain((x0, y0), (OBSTACLE_DX, OBSTACLE_DY), heights, name="trapezoid_obstacle")


def ramp(angle: float = RAMP_ANGLE, start_x: float = RAMP_START_X, rise: float = RAMP_RISE,
         half_width: float = 5.0) -> Terrain:
    """Level ground, then a slope of `angle` up along +x from start_x to a plateau `rise` high."""
    if not 0.0 < angle < math.pi / 2:
        raise TerrainError("angle", f"must be in (0, pi/2), got {angle}")
    run = rise / math.tan(angle)
    x = np.array([start_x, start_x + run])
    heights = np.tile([0.0, rise], (2, 1))
    return Terrain((x[0], -half_width), (run, 2 * half_width), heights, name="ramp")


def shipped_terrains() -> dict[str, tuple[Terrain, str]]:
    """name -> (terrain, description) for the files under terrains/, built from the rover description."""
    from archimede_description import load_rover

    rover = load_rover()
    run = OBSTACLE_HEIGHT / math.tan(OBSTACLE_SLOPE)
    return {
        "flat": (Terrain.flat(), "level ground at z = 0 (edge clamping extends it without bound)"),
        "ramp": (ramp(), f"level, then a {math.degrees(RAMP_ANGLE):.0f} deg slope along +x from "
                 f"x = {RAMP_START_X} m up to a plateau {RAMP_RISE} m high"),
        "trapezoid_obstacle": (
            trapezoid_obstacle(rover.geometry.track),
            f"paper case 2: trapezoid {OBSTACLE_HEIGHT} m high, {math.degrees(OBSTACLE_SLOPE):.0f} deg "
            f"flanks, flat top {OBSTACLE_TOP_LENGTH} m along x from x = {OBSTACLE_FOOT_X + run:.4f} m "
            f"(foot at x = {OBSTACLE_FOOT_X} m), {OBSTACLE_LATERAL_WIDTH} m wide across, centred on "
            f"the right wheels at y = {-rover.geometry.track / 2:.4f} m"),
    }


def source_terrain_dir() -> Path:
    return Path(__file__).resolve().parents[2] / "terrains"  # the package source's terrains/


def terrain_path(name: str) -> Path:
    """Path of a shipped terrain by name: the installed share, else the source tree."""
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory(PACKAGE)) / "terrains" / f"{name}.json")
    except (ImportError, LookupError, OSError, ValueError):
        pass
    candidates.append(source_terrain_dir() / f"{name}.json")
    for path in candidates:
        if path.is_file():
            return path
    known = sorted(p.stem for p in source_terrain_dir().glob("*.json"))
    raise TerrainError("terrain", f"no shipped terrain named {name!r} (known: {known})")


def write_shipped_terrains(directory: str | os.PathLike | None = None) -> list[Path]:
    """Regenerate the shipped terrain files (default: the package's terrains/ folder)."""
    out = Path(directory) if directory is not None else source_terrain_dir()
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, (terrain, description) in shipped_terrains().items():
        path = out / f"{name}.json"
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(dumps_terrain(terrain, description))
        os.replace(tmp, path)
        written.append(path)
    return written


if __name__ == "__main__":
    for written_path in write_shipped_terrains():
        print(f"wrote {written_path} ({written_path.stat().st_size} bytes)")
