"""Write the ros2 launch files from `stack.PROFILES`: `python -m archimede_bringup.launch_files`.

Why generated: they must say what `archimede up` does, profile by profile, and copies kept equal
by hand drift. A test regenerates them and compares with the committed files.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from archimede_bringup.stack import BUS_READY, LINK, PROFILES, ProcessSpec

LAUNCH_DIR = Path(__file__).resolve().parents[1] / "launch"
_DOC = '''"""GENERATED from archimede_bringup.stack (python -m archimede_bringup.launch_files): do not edit.

The `{profile}` profile for ros2 launch; the same processes and parameters as `./archimede up {profile}`.
"""
'''
_LINK = '''
# The bus's link: a path of this launch's own (per user and per launch): two stacks never share one.
LINK = os.environ.get("ARCHIMEDE_LINK") or os.path.join(
    os.environ.get("XDG_RUNTIME_DIR") or "/tmp", f"archimede-{profile}bus-{{os.getuid()}}-{{os.getpid()}}")
'''


def _imports(specs: tuple[ProcessSpec, ...], uses_link: bool) -> str:
    programs, gated = any(not s.ros for s in specs), any(s.ready for s in specs)
    lines = ["import os\n"] if uses_link else []
    lines.append("from launch import LaunchDescription")
    actions = [name for name, wanted in (("ExecuteProcess", programs), ("RegisterEventHandler", gated))
               if wanted]
    if actions:
        lines.append(f"from launch.actions import {', '.join(actions)}")
    if gated:
        lines.append("from launch.event_handlers import OnProcessIO")
    if programs:
        lines.append("from launch.substitutions import PathJoinSubstitution")
    if any(s.ros for s in specs):
        lines.append("from launch_ros.actions import Node")
    if programs:
        lines.append("from launch_ros.substitutions import FindPackagePrefix")
    return "\n".join(lines) + "\n"


def _lit(value: object) -> str:
    if value == LINK:
        return "LINK"
    return json.dumps(value) if isinstance(value, str) else repr(value)


def _program(spec: ProcessSpec) -> str:
    args = []
    for key, value in spec.options.items():
        flag = "--" + key.replace("_", "-")
        if value is True:
            args.append(_lit(flag))
        elif value is not False:
            args += [_lit(flag), _lit(value if value == LINK else str(value))]
    exe = f'FindPackagePrefix("{spec.package}"), "lib", "{spec.package}", "{spec.executable}"'
    lines, line = [], ""  # the arguments wrapped within the line length
    for arg in args:
        if line and len(line) + len(arg) + 14 > 100:
            lines.append(line)
            line = ""
        line += f"{arg}, "
    lines.append(line)
    body = "".join(f"            {text.rstrip()}\n" for text in lines)
    return (f'    {spec.name} = ExecuteProcess(\n        name="{spec.name}",\n        cmd=[\n'
            f'            PathJoinSubstitution([\n                {exe},\n            ]),\n'
            f'{body}        ],\n'
            f'        output="screen",\n    )\n')


def _node(spec: ProcessSpec) -> str:
    params = "".join(f'            "{k}": {_lit(v)},\n' for k, v in spec.parameters.items())
    return (f'    {spec.name} = Node(\n        package="{spec.package}", executable="{spec.executable}", '
            f'name="{spec.name}", output="screen",\n        parameters=[{{\n{params}        }}],\n    )\n')


def launch_file(profile: str) -> str:
    specs = PROFILES[profile]
    uses_link = any(LINK in (*s.parameters.values(), *s.options.values()) for s in specs)
    text = _DOC.format(profile=profile) + "\n" + _imports(specs, uses_link)
    text += _LINK.format(profile=profile) if uses_link else ""
    text += "\n\ndef generate_launch_description():\n"
    for spec in specs:
        text += _node(spec) if spec.ros else _program(spec)
    # A process that must be ready first (a bus creating its link) starts the rest when it says so.
    started: list[str] = []
    pending: list[str] = []
    gate = None
    for spec in specs:
        (pending if gate else started).append(spec.name)
        if spec.ready and gate is None:
            gate = spec
    if gate is not None and pending:
        text += (f"    {gate.name}_ready = OnProcessIO(\n        target_action={gate.name},\n"
                 f"        on_stdout=lambda event: [{', '.join(pending)}] if {json.dumps(BUS_READY)} in "
                 f"event.text.decode() else None,\n    )\n")
        started.append(f"RegisterEventHandler({gate.name}_ready)")
    text += f"    return LaunchDescription([{', '.join(started)}])\n"
    return text


def main(argv: list[str] | None = None) -> int:
    out = Path(argv[0]) if argv else LAUNCH_DIR
    for path in out.glob("*.launch.py"):
        if path.name.removesuffix(".launch.py") not in PROFILES:
            path.unlink()
    for profile in PROFILES:
        (out / f"{profile}.launch.py").write_text(launch_file(profile))
    print(f"wrote {len(PROFILES)} launch files to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
