"""A fitted model as a file, and the simulated rover built from it.

`archimede sim fidelity` fits what the model lacks on a recording; this file is how the fit leaves
the tool: `sim serve --model FILE` (so `archimede up sim --set sim.model=FILE`) and `archimede resim
--model FILE` run the rover with it, and `sim drop --fitted` reads a drop report's final model.

  {"format": "archimede-fitted-model/1",
   "model": {"extensions": {name: {parameter: value}}, "overrides": {description key: value}},
   "latency_s": 0.0,                      # actuation latency (below)
   "fitted_on": "...", "verdict": "..."}  # what it came from, for the reader (not read back)

The model is an `extensions.Variant` (physics by name from extensions.LIBRARY, description
overrides checked on the rover). Latency is apart because the extension interface has no delay
state: it acts in the motors' engine seam (`LatentEngine`), goal registers taking effect
`latency_s` after the bus delivered them. A fit carries it as the pseudo-override LATENCY (so a
catalog candidate can vary it like any number); `FittedModel.from_variant` takes it out.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

from archimede_sim.model.extensions import Variant

FORMAT = "archimede-fitted-model/1"
LATENCY = "actuation.latency_s"  # pseudo-override of a fit's Variant: the latency [s]
MAX_LATENCY_S = 1.0  # s: beyond it the rover would be undrivable, so it is a units mistake


class FittedModelError(ValueError):
    """A fitted-model file that cannot be used; the message names the file and what is wrong."""


@dataclass(frozen=True)
class FittedModel:
    variant: Variant = field(default_factory=Variant)
    latency: float = 0.0  # s
    source: str = ""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.latency) and 0.0 <= self.latency <= MAX_LATENCY_S):
            raise FittedModelError(f"latency_s must be within 0-{MAX_LATENCY_S:g} s, got {self.latency!r}")

    @classmethod
    def from_variant(cls, variant: Variant, source: str = "") -> FittedModel:
        """A fit's Variant, its LATENCY pseudo-override taken out as the latency."""
        overrides = dict(variant.overrides)
        latency = float(overrides.pop(LATENCY, 0.0))
        return cls(Variant(variant.extensions, dict(variant.extension_values), overrides), latency, source)

    @property
    def empty(self) -> bool:
        v = self.variant
        return not (v.extensions or v.overrides or self.latency)

    def as_dict(self) -> dict:
        return {"format": FORMAT, "model": self.variant.as_dict(), "latency_s": self.latency}

    def describe(self) -> str:
        """One line for a terminal or a report."""
        parts = [f"{name}({', '.join(f'{k}={v:.4g}' for k, v in params.items())})"
                 for name, params in self.variant.as_dict()["extensions"].items()]
        parts += [f"{k}={v:.4g}" for k, v in self.variant.overrides.items()]
        if self.latency:
            parts.append(f"latency {self.latency * 1e3:.1f} ms")
        return ", ".join(parts) or "the model as described"

    def rover(self, rover):
        """The description with the model's overrides applied (DescriptionError names a bad one)."""
        if not self.variant.overrides:
            return rover
        from archimede_description import with_overrides

        return with_overrides(rover, dict(self.variant.overrides))


def parse_fitted(data, source: str = "fitted model") -> FittedModel:
    """A fitted model from its file's data; a `sim fidelity` drop report (its final.model) too."""
    if not isinstance(data, dict):
        raise FittedModelError(f"{source}: must be a JSON object")
    if data.get("format") != FORMAT:
        final = data.get("final")
        if isinstance(final, dict) and isinstance(final.get("model"), dict):  # a drop report
            data = {"model": final["model"], "latency_s": 0.0}
        else:
            raise FittedModelError(f"{source} is not a `sim fidelity` report (no final.model) nor a "
                                   f"fitted model (format {FORMAT!r})")
    latency = data.get("latency_s", 0.0)
    if isinstance(latency, bool) or not isinstance(latency, (int, float)):
        raise FittedModelError(f"{source}: latency_s must be a number of seconds, got {latency!r}")
    try:
        variant = Variant.from_dict(data.get("model") or {})
        return FittedModel(variant, float(latency), source)
    except FittedModelError as exc:
        raise FittedModelError(f"{source}: {exc}") from None
    except (TypeError, AttributeError, KeyError):
        raise FittedModelError(f"{source}: its model is malformed") from None
    except ValueError as exc:
        raise FittedModelError(f"{source}: {exc}") from None


def load_fitted(path: str | Path) -> FittedModel:
    from archimede_description.inputs import InputFileError, load_json

    try:
        data = load_json(Path(path), "fitted model")
    except InputFileError as exc:
        raise FittedModelError(str(exc)) from None
    return parse_fitted(data, str(path))


def write_fitted(path: str | Path, model: FittedModel, **about) -> Path:
    """The file `sim serve --model` and `resim --model` load (written whole, then moved into place)."""
    from archimede_description.outputs import write_json

    return write_json(Path(path), {**model.as_dict(), **about})


class LatentEngine:
    """A motors' engine whose goal registers take effect `latency` seconds after they were loaded
    (the rest of the seam, and every attribute of the engine, passes through)."""

    def __init__(self, engine, latency: float):
        self._engine = engine
        self.latency = float(latency)
        self._queue: deque = deque()

    def __getattr__(self, name):
        return getattr(self._engine, name)

    def load(self, inputs) -> None:
        self._queue.append((self._engine.time + self.latency, inputs.copy()))

    def run(self, until: float) -> None:
        while self._queue and self._queue[0][0] <= until:
            due, inputs = self._queue.popleft()
            self._engine.run(due)
            self._engine.load(inputs)
        self._engine.run(until)


def build_engine(ids, model: FittedModel | None = None, *, rover, **engine_options):
    """The simulated rover's engine (plant.SimEngine) with a fitted model: its overrides on the
    rover, its extensions in the model, its latency in the seam."""
    from archimede_sim.plant.engine import SimEngine

    model = model or FittedModel()
    v = model.variant
    replacing = [e.name for e in v.extensions if e.replaces]
    if replacing:
        raise FittedModelError(f"{model.source or 'the model'}: {replacing[0]} replaces the motors, which "
                               "the bus drives here: it runs only in the offline studies (sim drop)")
    engine = SimEngine(ids, rover=model.rover(rover), extensions=v.extensions,
                       extension_values=v.extension_values, **engine_options)
    return LatentEngine(engine, model.latency) if model.latency > 0.0 else engine
