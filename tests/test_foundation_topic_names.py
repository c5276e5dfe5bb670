"""Topic names are spelled once (archimede_description.topics): no package code writes one out.

A renamed topic then changes everywhere at once, and a typo cannot leave one process publishing on
a name nobody subscribes to.
"""

from __future__ import annotations

import ast
from pathlib import Path

from archimede_description import topics

ROOT = Path(__file__).resolve().parents[1] / "ros2_ws" / "src"
NAMES = {value for key, value in vars(topics).items() if key.isupper() and isinstance(value, str)}


def _spelled_out(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), str(path))
    return [(node.lineno, node.value) for node in ast.walk(tree)
            if isinstance(node, ast.Constant) and node.value in NAMES]


def test_no_package_code_spells_out_a_topic_name():
    offenders = []
    for path in sorted(ROOT.glob("*/archimede_*/**/*.py")):
        if path.name == "topics.py" and path.parent.name == "archimede_description":
            continue
        offenders += [f"{path.relative_to(ROOT)}:{line}: {name!r}" for line, name in _spelled_out(path)]
    assert not offenders, "use archimede_description.topics:\n" + "\n".join(offenders)


def test_the_scan_finds_a_spelled_out_name(tmp_path):
    sample = tmp_path / "node.py"
    sample.write_text('pub = node.create_publisher(Odometry, "/odom", 10)\n')
    assert _spelled_out(sample) == [(1, "/odom")]
