"""The ros2 launch files say the same as the launcher's description (archimede_bringup.stack).

launch / launch_ros are not installable here, so each launch file is executed against small
recording stand-ins for the handful of launch classes it uses; what it declares is then compared
field by field with the profile `archimede up` runs.
"""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import pytest

from archimede_bringup.stack import PROFILES, ProcessSpec

LAUNCH_DIR = Path(__file__).resolve().parents[1] / "ros2_ws/src/archimede_bringup/launch"


class _Recorded:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def _stub_modules() -> dict[str, types.ModuleType]:
    mods = {name: types.ModuleType(name) for name in (
        "launch", "launch.actions", "launch.substitutions", "launch_ros", "launch_ros.actions",
        "launch_ros.substitutions")}
    for mod, names in (("launch", ["LaunchDescription"]),
                       ("launch.actions", ["ExecuteProcess", "TimerAction"]),
                       ("launch.substitutions", ["PathJoinSubstitution"]),
                       ("launch_ros.actions", ["Node"]),
                       ("launch_ros.substitutions", ["FindPackagePrefix"])):
        for n in names:
            setattr(mods[mod], n, type(n, (_Recorded,), {}))
    return mods


def _load(path: Path, monkeypatch) -> list[ProcessSpec]:
    for name, mod in _stub_modules().items():
        monkeypatch.setitem(sys.modules, name, mod)
    spec = importlib.util.spec_from_file_location(f"launchfile_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    out: list[ProcessSpec] = []

    def visit(action, settle_for_previous: float = 0.0) -> None:
        kind = type(action).__name__
        if kind == "TimerAction":
            if out:
                out[-1] = _with_settle(out[-1], action.kwargs["period"])
            for a in action.kwargs["actions"]:
                visit(a)
        elif kind == "Node":
            kw = action.kwargs
            params: dict = {}
            for p in kw.get("parameters", []):
                params.update(p)
            out.append(ProcessSpec(kw["name"], kw["package"], kw["executable"], params,
                                   tuple(kw.get("arguments", ())), ros=True))
        elif kind == "ExecuteProcess":
            cmd = action.kwargs["cmd"]
            join = cmd[0].args[0]
            package = join[0].args[0]
            assert join[1:3] == ["lib", package], f"{path.name}: {join}"
            out.append(ProcessSpec(action.kwargs["name"], package, join[3], {}, tuple(cmd[1:]), ros=False))
        else:
            raise AssertionError(f"{path.name}: unexpected launch action {kind}")

    for action in description.args[0]:
        visit(action)
    return out


def _with_settle(spec: ProcessSpec, settle: float) -> ProcessSpec:
    from dataclasses import replace

    return replace(spec, settle_s=float(settle))


@pytest.mark.parametrize("profile", sorted(PROFILES))
def test_launch_file_matches_profile(profile, monkeypatch):
    path = LAUNCH_DIR / f"{profile}.launch.py"
    assert path.is_file(), f"profile {profile!r} has no launch file {path.name}"
    assert _load(path, monkeypatch) == list(PROFILES[profile])


def test_every_launch_file_is_a_profile():
    names = {p.name.removesuffix(".launch.py") for p in LAUNCH_DIR.glob("*.launch.py")}
    assert names == set(PROFILES)


@pytest.mark.parametrize("profile, other", [("sim", "fake"), ("fake", "sim")])
def test_each_bus_profile_serves_its_own_per_user_link(profile, other):
    """A bus stack's link is per user and never the other stack's, and its driver opens it."""
    import os

    bus, driver, _ = PROFILES[profile]
    link = bus.arguments[bus.arguments.index("--link") + 1]
    other_links = {a for s in PROFILES[other] for a in s.arguments} | {s.parameters.get("port") for s in
                                                                        PROFILES[other]}
    assert link not in other_links
    assert str(os.getuid()) in link
    assert driver.parameters["port"] == link
