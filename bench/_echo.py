"""A trivial echo process on a pseudo-terminal: the host's own floor for a round trip on a pty.

Run as a program with the link path; it echoes what it reads (at most `--cut` bytes of each read).
The benches time a plain client against it in the same run as the bus they measure.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
import tty
from pathlib import Path


def start(link: Path, cut: int = 4096) -> subprocess.Popen:
    """The echo process serving on `link` (once the link exists)."""
    proc = subprocess.Popen([sys.executable, __file__, str(link), str(cut)])
    end = time.monotonic() + 20
    while not link.exists():
        if time.monotonic() > end or proc.poll() is not None:
            raise RuntimeError(f"the echo process made no link {link}")
        time.sleep(0.05)
    return proc


def _serve(link: str, cut: int) -> None:
    master, slave = os.openpty()
    tty.setraw(slave)
    os.symlink(os.ttyname(slave), link + ".tmp")
    os.replace(link + ".tmp", link)
    while True:
        os.write(master, os.read(master, 4096)[:cut])


if __name__ == "__main__":
    _serve(sys.argv[1], int(sys.argv[2]))
