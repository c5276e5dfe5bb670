"""Where every benchmark puts its figures: bench/results/<name>.json, also printed."""

from __future__ import annotations

import json
from pathlib import Path


def publish(path: Path, figures: dict) -> None:
    """Write the figures as JSON (creating bench/results/) and print them."""
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(figures, indent=2)
    path.write_text(text + "\n")
    print(text)
