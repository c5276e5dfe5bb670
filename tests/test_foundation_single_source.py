"""The rover description is the only place the rover's numbers live.

Scans the stack's Python sources for the distinctive numbers of archimede.yaml (geometry, limits,
masses, preloads, motor figures). A hit outside the description package means a number was
copied into code instead of read from the one file. A line that holds such a number for another
reason (a table of the paper's initial conditions, a cache key) says so with a trailing
`# not-rover-data: <why>` comment.
"""

from __future__ import annotations

import re
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
DESCRIPTION = ROOT / "ros2_ws/src/archimede_description/config/archimede.yaml"
SKIP_PARTS = {"_generated", "test", "tests", "build", "install", "log", ".venv"}


def _distinctive_numbers() -> set[str]:
    """Numbers of the description with two or more significant digits (0.5 or 3.0 are too common to tell)."""
    values: set[str] = set()

    def walk(node):
        if isinstance(node, dict):
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)
        elif isinstance(node, float) and node != 0.0:
            text = repr(abs(node))
            digits = re.sub(r"[^0-9]", "", text.split("e")[0]).strip("0")
            if len(digits) >= 2:
                values.add(text)

    walk(yaml.safe_load(DESCRIPTION.read_text()))
    return values


def _sources():
    for path in (ROOT / "ros2_ws/src").rglob("*.py"):
        rel = path.relative_to(ROOT)
        if SKIP_PARTS & set(rel.parts) or "archimede_description" in rel.parts:
            continue
        yield rel, path.read_text()


def test_scanner_sees_the_key_numbers():
    numbers = _distinctive_numbers()
    for must in ("0.72", "0.443", "0.085", "1.6057", "0.5875", "4.817", "9.91", "1.267"):
        assert must in numbers, must


def test_no_rover_number_is_repeated_in_code():
    numbers = _distinctive_numbers()
    pattern = re.compile(r"(?<![\w.])(\d+\.\d+(?:e[-+]?\d+)?)(?![\w.])")
    hits = []
    for rel, text in _sources():
        for lineno, line in enumerate(text.splitlines(), 1):
            code, _, comment = line.partition("#")
            if "not-rover-data:" in comment:
                continue
            for match in pattern.finditer(code):
                if repr(float(match.group(1))) in numbers:
                    hits.append(f"{rel}:{lineno}: {match.group(1)}")
    assert not hits, "rover numbers copied into code (read them from the description):\n" + "\n".join(hits)
