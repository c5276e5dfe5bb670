"""Dependencies run one way: description at the bottom, bringup on top, nothing imports upward.

Reads every import statement of each package's Python sources (tests included) and checks it
against the allowed layering, so a convenient import across layers fails here, not in review.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "ros2_ws/src"
OURS = {"archimede_description", "archimede_kinematics", "archimede_driver", "archimede_sim",
        "archimede_fidelity", "archimede_bringup", "archimede_msgs"}
ALLOWED = {
    "archimede_description": set(),
    "archimede_kinematics": {"archimede_description", "archimede_msgs"},
    "archimede_driver": {"archimede_description", "archimede_msgs"},
    "archimede_sim": {"archimede_description", "archimede_driver", "archimede_msgs"},
    # the fidelity tool sits above the simulator and uses only its public interfaces; a re-simulated
    # drive runs the kinematics' and the driver's cores in its loop, as the stack does
    "archimede_fidelity": {"archimede_description", "archimede_sim", "archimede_kinematics",
                           "archimede_driver", "archimede_msgs"},
    "archimede_bringup": OURS - {"archimede_bringup"},
}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names & OURS


def test_every_package_is_checked():
    python_packages = {p.name for p in SRC.iterdir() if (p / "setup.py").is_file()}
    assert python_packages == set(ALLOWED)


def test_no_package_imports_upward():
    bad = []
    for package, allowed in ALLOWED.items():
        for path in sorted((SRC / package).rglob("*.py")):
            for name in sorted(_imports(path) - allowed - {package}):
                bad.append(f"{path.relative_to(ROOT)} imports {name}")
    assert not bad, "imports against the layering:\n" + "\n".join(bad)


# Within the simulator: the model at the bottom, its studies above it, the closed-loop plant above
# both, the command line on top; a subpackage names what it may import of its siblings.
SIM = SRC / "archimede_sim" / "archimede_sim"
SIM_ALLOWED = {"model": {"model"}, "studies": {"model", "studies"}, "plant": {"model", "studies", "plant"}}


def _sim_imports(path: Path) -> set[str]:
    """The archimede_sim subpackages (or top-level modules) `path` imports."""
    tree = ast.parse(path.read_text(), filename=str(path))
    names = set()
    for node in ast.walk(tree):
        modules = []
        if isinstance(node, ast.Import):
            modules = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            modules = [node.module] if node.module != "archimede_sim" else [
                f"archimede_sim.{a.name}" for a in node.names]
        names |= {m.split(".")[1] for m in modules if m.startswith("archimede_sim.")}
    return names


def test_the_simulator_subpackages_import_downward_only():
    bad = []
    for sub, allowed in SIM_ALLOWED.items():
        for path in sorted((SIM / sub).rglob("*.py")):
            for name in sorted(_sim_imports(path) - allowed):
                bad.append(f"{path.relative_to(ROOT)} imports archimede_sim.{name}")
    assert not bad, "imports against the simulator's layering:\n" + "\n".join(bad)


def test_the_simulator_has_no_loose_modules_but_its_command_line():
    loose = {p.name for p in SIM.glob("*.py")} - {"__init__.py", "cli.py"}
    assert not loose, f"archimede_sim modules outside model/, studies/, plant/: {sorted(loose)}"
