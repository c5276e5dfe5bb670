"""What a simulated run was made on, as plain data: written by `sim serve`, read back by resim.

A recording of the simulated stack is only re-simulated faithfully on the same ground, from the
same start, with the same rover and model. `sim serve` publishes this document (JSON, latched on
topics.SIM_SCENARIO); the recorder writes it into the recording's metadata (record
METADATA_NAME); `archimede resim` rebuilds the run from it. The whole terrain and the rover
description travel in it (a terrain file or a description edited after the run cannot change
what it was made on); their digests let a reader see at a glance whether two runs shared them.

  {"format": "archimede-sim-scenario/1",
   "terrain": {"name": ..., "spec": what --terrain was given, "sha256": of "json", "json": the grid},
   "start": {"x": m, "y": m}, "integrator": ..., "lockstep_s": s,
   "rover": {"digest": ..., "source": file, "description": the description as plain data},
   "model": a fitted model (archimede_sim.plant.fitted) or null}
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass

FORMAT = "archimede-sim-scenario/1"
METADATA_NAME = "archimede.sim"  # the MCAP metadata record the recorder writes it into
MAX_BYTES = 20_000_000  # a terrain of 4 million nodes is some 40 MB of JSON: beyond this, not ours


class ScenarioRecordError(ValueError):
    """A scenario document that cannot be used; the message names the field."""


@dataclass(frozen=True)
class SimScenario:
    terrain: object  # terrain.Terrain
    terrain_name: str
    terrain_sha256: str
    start_xy: tuple[float, float]
    integrator: str
    lockstep_s: float
    rover: object  # archimede_description.Rover
    rover_digest: str
    model: object  # fitted.FittedModel

    def summary(self) -> dict:
        """The small part, for a report: names and digests, not the grid."""
        return {"terrain": self.terrain_name, "terrain_sha256": self.terrain_sha256,
                "start": {"x": self.start_xy[0], "y": self.start_xy[1]}, "integrator": self.integrator,
                "lockstep_s": self.lockstep_s, "rover_digest": self.rover_digest,
                "model": self.model.describe()}


def document(*, terrain, spec: str, start_xy, integrator: str, lockstep_s: float, rover, model) -> str:
    """The JSON text `sim serve` publishes."""
    from archimede_description.rover import as_plain, digest
    from archimede_sim.studies.terrain import dumps_terrain

    grid = dumps_terrain(terrain)
    return json.dumps({
        "format": FORMAT,
        "terrain": {"name": terrain.name or spec, "spec": spec,
                    "sha256": hashlib.sha256(grid.encode()).hexdigest(), "json": grid},
        "start": {"x": float(start_xy[0]), "y": float(start_xy[1])},
        "integrator": integrator,
        "lockstep_s": float(lockstep_s),
        "rover": {"digest": digest(rover), "source": str(rover.source),
                  "description": {k: v for k, v in as_plain(rover).items() if k != "source"}},
        "model": None if model is None or model.empty else model.as_dict(),
    }, allow_nan=False)


def metadata(text: str) -> dict[str, str]:
    """The MCAP metadata record's string map: the document whole, and its names and digests
    beside it so `mcap info`-like tools show them without parsing."""
    data = json.loads(text)
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"not a {FORMAT} document")
    return {"format": FORMAT, "terrain": str(data["terrain"]["name"]),
            "terrain_sha256": str(data["terrain"]["sha256"]),
            "start_x": repr(data["start"]["x"]), "start_y": repr(data["start"]["y"]),
            "rover_digest": str(data["rover"]["digest"]), "scenario": text}


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioRecordError(f"{where}: must be a finite number, got {value!r}")
    return float(value)


def parse(text: str, source: str = "scenario") -> SimScenario:
    """The scenario a document describes, every part checked (terrain, rover, model rebuilt)."""
    from archimede_description import DescriptionError
    from archimede_description.inputs import shown
    from archimede_description.rover import rover_from_plain
    from archimede_sim.plant.fitted import FittedModel, FittedModelError, parse_fitted
    from archimede_sim.studies.terrain import TerrainError, terrain_from_dict

    if len(text) > MAX_BYTES:
        raise ScenarioRecordError(f"{source}: {len(text)} characters, more than {MAX_BYTES}")
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, RecursionError):
        raise ScenarioRecordError(f"{source}: not JSON ({shown(text)})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ScenarioRecordError(f"{source}: not a {FORMAT} document")
    try:
        terrain_part, start, rover_part = data["terrain"], data["start"], data["rover"]
        grid = terrain_part["json"]
        terrain = terrain_from_dict(json.loads(grid))
        x, y = _number(start["x"], f"{source}: start.x"), _number(start["y"], f"{source}: start.y")
        rover = rover_from_plain(rover_part["description"], f"{source} (recorded description)")
        model = (parse_fitted(data["model"], f"{source}: model") if data.get("model")
                 else FittedModel())
        return SimScenario(terrain, str(terrain_part.get("name", "")),
                           hashlib.sha256(grid.encode()).hexdigest(), (x, y), str(data.get("integrator", "")),
                           _number(data.get("lockstep_s", 0.0), f"{source}: lockstep_s"), rover,
                           str(rover_part.get("digest", "")), model)
    except (KeyError, TypeError, AttributeError) as exc:
        raise ScenarioRecordError(f"{source}: missing or malformed field {shown(str(exc))}") from None
    except (TerrainError, json.JSONDecodeError, RecursionError) as exc:
        raise ScenarioRecordError(f"{source}: its terrain: {exc}") from None
    except (DescriptionError, FittedModelError) as exc:
        raise ScenarioRecordError(f"{source}: {exc}") from None
