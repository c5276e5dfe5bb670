"""A fake bus as two processes: the engine here, the responder (pty, control tables) apart.

Why two processes: the responder must answer within the XM430's timing whatever the physics is
doing. In a process of its own it waits on nothing but the pty and the scheduler (it sleeps most
of the time, so the kernel wakes it promptly even beside CPU-bound programs); the engine steps in
the host process, which may also run a ROS node. They share a `MotorLink` in a memfd.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from collections.abc import Sequence

from archimede_driver.motor_link import ENGINE_NICE, EngineRunner, MotorLink, couple
from archimede_driver.scheduling import RESPONDER_PRIORITY, check_priority


class BusHost:
    """Run `engine` behind a responder process serving `ids` at `baud` on the pty link `path`.

    start() returns once the responder has its link (or raises RuntimeError with its complaint);
    the engine then steps in real time in a thread of this process until stop()."""

    def __init__(self, engine, ids: Sequence[int], baud: int, path: str, *, chunk: float,
                 control: str | None = None, priority: int = RESPONDER_PRIORITY, name: str = "fakebus",
                 lockstep: float = 0.0, engine_priority: int = 0,
                 engine_nice: int = ENGINE_NICE):
        self.engine, self.ids, self.baud, self.path = engine, list(ids), int(baud), str(path)
        self.control, self.priority, self.name = control, check_priority(priority, "priority"), name
        self.link = MotorLink.create(len(self.ids))
        self.runner = EngineRunner(engine, self.link, chunk, lockstep=lockstep, priority=engine_priority,
                                   nice=engine_nice)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.responder: subprocess.Popen | None = None

    def start(self, ready_timeout: float = 30.0) -> None:
        couple(self.engine, self.link, self.engine.time, 0)  # present values before the first packet
        cmd = [sys.executable, "-m", "archimede_driver.fakebus_server", "--motors-fd", str(self.link.fd),
               "--link", self.path, "--ids", ",".join(map(str, self.ids)), "--baud", str(self.baud),
               "--name", self.name, "--priority", str(self.priority)]
        if self.control:
            cmd += ["--control", self.control]
        # A session of its own: kernels that share CPU time between sessions (autogroup) then never
        # charge it for the engine's appetite. It dies with this process (PR_SET_PDEATHSIG).
        self.responder = subprocess.Popen(cmd, pass_fds=(self.link.fd,), stdout=subprocess.PIPE,
                                          stderr=subprocess.STDOUT, text=True, start_new_session=True)
        line = self.responder.stdout.readline()  # its start-up line (" -> /dev/pts/N"), or its complaint
        if " -> " not in line:
            rest = (line + self.responder.stdout.read()).strip()
            self.responder.wait(timeout=ready_timeout)
            self.link.close()
            raise RuntimeError(rest or f"the responder exited with code {self.responder.returncode}")
        print(line.rstrip(), flush=True)
        threading.Thread(target=self._relay, daemon=True).start()
        self._thread = threading.Thread(target=self.runner.run, args=(self._stop,), name="engine",
                                        daemon=True)
        self._thread.start()

    def _relay(self) -> None:
        for line in self.responder.stdout:
            print(line.rstrip(), flush=True)

    @property
    def alive(self) -> bool:
        return self.responder is not None and self.responder.poll() is None

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        if self.responder is not None and self.responder.poll() is None:
            self.responder.terminate()
            try:
                self.responder.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.responder.kill()
                self.responder.wait()
        self.link.close()

    def __enter__(self) -> BusHost:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def default_link(kind: str) -> str:
    """A link path of this process's own (per user and per process), for a bus nobody named."""
    base = os.environ.get("XDG_RUNTIME_DIR") or "/tmp"
    return os.path.join(base, f"archimede-{kind}-{os.getuid()}-{os.getpid()}")
