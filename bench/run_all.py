"""Run every benchmark in bench/ in turn; each writes bench/results/<name>.json and prints it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def main() -> int:
    here = Path(__file__).resolve().parent
    failed = []
    for script in sorted(here.glob("bench_*.py")):
        print(f"[bench] {script.name}", flush=True)
        if subprocess.run([sys.executable, str(script)]).returncode != 0:
            failed.append(script.name)
    if failed:
        print(f"[bench] FAILED: {', '.join(failed)}", file=sys.stderr)
        return 1
    print(f"[bench] results in {here / 'results'}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
