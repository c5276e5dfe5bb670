"""Apply the two known workarounds for ROS 2 Jazzy installed from PyPI wheels.

The wheels' exported CMake files name the build machine's Python include directories
(/opt/python/cp311-cp311/...), and CMake's generate step then fails with "includes non-existent
path". Rewrite those strings to this interpreter's include dir and numpy's include dir.
(The other workaround, the missing CMake dependencies, is handled by pinning them in
requirements.lock.) Idempotent: a second run changes nothing.
"""

import sys
import sysconfig
from pathlib import Path

import numpy

BUILD_PY_INCLUDE = "/opt/python/cp311-cp311/include/python3.11"
BUILD_NUMPY_INCLUDE = "/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"


def main() -> int:
    prefix = Path(sys.prefix) / "share"
    replacements = {
        BUILD_NUMPY_INCLUDE: numpy.get_include(),
        BUILD_PY_INCLUDE: sysconfig.get_paths()["include"],
    }
    changed = 0
    for path in prefix.rglob("*.cmake"):
        try:
            text = path.read_text()
        except (UnicodeDecodeError, OSError):
            continue
        new = text
        for old, repl in replacements.items():
            new = new.replace(old, repl)
        if new != text:
            path.write_text(new)
            changed += 1
    print(f"fix_ros_wheels: rewrote {changed} CMake file(s) under {prefix}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
