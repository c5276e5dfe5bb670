"""The fake bus's protocol side and its motors' engine, coupled through shared memory.

Why shared memory and not a call: on the real rover the motors answer the bus within microseconds
whatever their loops are doing. So the bus's protocol side (`FakeBus` behind the pty) never waits
for the physics: it writes the goal registers into a `MotorLink` and reads the latest present
values from it, and an `EngineRunner` elsewhere (another thread, or another process with the link
in a memfd) steps the engine. Neither side ever waits for the other: each record is triple
buffered, so a reader always finds a complete record even if the writer was preempted half-way
through the next one (a seqlock would make the reader spin on a preempted writer).

Records: inputs (goal registers, written by the protocol side), outputs and the motors' clock
(written by the engine), and per-motor event counters (REBOOT, multi-turn CLEAR) the protocol side
increments and the engine acts on.
"""

from __future__ import annotations

import contextlib
import mmap
import os
import threading
import time
from dataclasses import dataclass

import numpy as np

from archimede_driver.motor_engine import INPUT_DTYPE, OUTPUT_DTYPE
from archimede_driver.scheduling import check_priority, request_fifo

SLOTS = 3
EVENTS = ("reboot", "clear_turns")
_HEADER = 8  # int64 words: inputs published, outputs published, motors; the rest spare
MAX_LAG_S = 0.1  # s the motors' clock may trail real time before it is let fall behind for good
ENGINE_NICE = 5  # a simulated rover's physics thread: on a busy machine it yields first


FREE_RUN_AFTER_S = 0.5  # s of real time without a packet from the host: lockstep lets the engine run free


def _size(n: int) -> int:
    return 8 * _HEADER + SLOTS * n * INPUT_DTYPE.itemsize + SLOTS * 8 + SLOTS * n * OUTPUT_DTYPE.itemsize \
        + n * len(EVENTS) * 8 + 2 * 8


class MotorLink:
    """The shared records of n motors, in a buffer of its own (`MotorLink(n)`, one process) or in
    a memfd another process can map (`MotorLink.create(n)` / `MotorLink.attach(fd)`)."""

    def __init__(self, n: int, buffer=None, fd: int | None = None, fresh: bool = True):
        if n < 1:
            raise ValueError(f"a motor link needs at least one motor, got {n}")
        self.n, self.fd = n, fd
        self._buffer = buffer if buffer is not None else bytearray(_size(n))
        views, offset = [], 0
        for dtype, shape in ((np.int64, (_HEADER,)), (INPUT_DTYPE, (SLOTS, n)), (np.float64, (SLOTS,)),
                             (OUTPUT_DTYPE, (SLOTS, n)), (np.int64, (n, len(EVENTS))), (np.float64, (2,))):
            count = int(np.prod(shape))
            views.append(np.frombuffer(self._buffer, dtype, count, offset).reshape(shape))
            offset += count * np.dtype(dtype).itemsize
        self._header, self._inputs, self._times, self._outputs, self._events, self._contact = views
        if fresh:
            self._header[2] = n
        self._seen_events = self._events.copy()

    @classmethod
    def create(cls, n: int) -> MotorLink:
        """A link in a memfd (no name in /dev/shm to leak); pass `fd` to the other process."""
        fd = os.memfd_create("archimede-motors", 0)
        os.ftruncate(fd, _size(n))
        return cls(n, mmap.mmap(fd, _size(n)), fd)

    @classmethod
    def attach(cls, fd: int) -> MotorLink:
        size = os.fstat(fd).st_size
        buffer = mmap.mmap(fd, size)
        n = int(np.frombuffer(buffer, np.int64, 1, 16)[0])
        if n < 1 or size != _size(n):
            raise ValueError(f"file descriptor {fd} does not hold a motor link")
        return cls(n, buffer, fd, fresh=False)

    # -- the protocol side --------------------------------------------------------------------
    def send_inputs(self, inputs: np.ndarray) -> None:
        self._publish(0, self._inputs, inputs)

    def send_event(self, kind: str, index: int) -> None:
        self._events[index, EVENTS.index(kind)] += 1

    def host_contact(self, clock: float) -> None:
        """A packet from the host arrived, at the motors' `clock`: lockstep's reference."""
        self._contact[1] = time.monotonic()
        self._contact[0] = clock

    def last_contact(self) -> tuple[float, float]:
        """(motors' clock, real time) at the host's last packet; real time 0 before any."""
        return float(self._contact[0]), float(self._contact[1])

    def receive(self) -> tuple[float, np.ndarray] | None:
        """(the motors' clock [s], outputs) as last published, or None before the engine's first."""
        got = self._read(1, self._outputs, self._times)
        if got is None:
            return None
        record, clock = got
        return clock, record

    @property
    def outputs_published(self) -> int:
        """How many output records the engine has published (changes when the motors moved)."""
        return int(self._header[1])

    # -- the engine side ----------------------------------------------------------------------
    def take_inputs(self, since: int) -> tuple[int, np.ndarray | None]:
        """(publication count, inputs if published after `since`, else None)."""
        count = int(self._header[0])
        if count == since:
            return count, None
        got = self._read(0, self._inputs)
        return (count, None) if got is None else (count, got[0])

    def take_events(self) -> list[tuple[str, int]]:
        now = self._events.copy()
        new = now - self._seen_events
        if not new.any():  # the usual case, every chunk: keep it cheap
            return []
        self._seen_events = now
        return [(EVENTS[k], int(i)) for i, k in zip(*np.nonzero(new), strict=True) for _ in range(new[i, k])]

    def publish(self, clock: float, outputs: np.ndarray) -> None:
        slot = (int(self._header[1]) + 1) % SLOTS
        self._times[slot] = clock
        self._publish(1, self._outputs, outputs, slot)

    # -- triple buffering -----------------------------------------------------------------------
    def _publish(self, which: int, slots: np.ndarray, record: np.ndarray, slot: int | None = None) -> None:
        count = int(self._header[which])
        slot = (count + 1) % SLOTS if slot is None else slot
        slots[slot] = record
        self._header[which] = count + 1  # one aligned 8-byte store: the record is now visible

    def _read(self, which: int, slots: np.ndarray, times: np.ndarray | None = None):
        """(the latest record, its time if `times`), or None before the first."""
        while True:
            count = int(self._header[which])
            if count == 0:
                return None
            slot = count % SLOTS
            record = slots[slot].copy()
            stamp = float(times[slot]) if times is not None else None
            # The writer reuses this slot only after publishing twice more.
            if int(self._header[which]) - count < SLOTS - 1:
                return record, stamp

    def close(self) -> None:
        if isinstance(self._buffer, mmap.mmap):
            del self._header, self._inputs, self._times, self._outputs, self._events, self._contact
            self._buffer.close()
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


def couple(engine, link: MotorLink, until: float, inputs_seen: int) -> int:
    """One exchange: the protocol side's events and new inputs into the engine, the engine run to
    `until`, its outputs published. Returns the inputs' publication count now seen."""
    for kind, index in link.take_events():
        getattr(engine, kind)(index)
    inputs_seen, inputs = link.take_inputs(inputs_seen)
    if inputs is not None:
        engine.load(inputs)
    engine.run(until)
    link.publish(engine.time, engine.outputs())
    return inputs_seen


@dataclass
class Pacing:
    """How the motors' clock kept up with real time: counted, never hidden."""

    wall_s: float = 0.0  # real time elapsed since the runner started
    motor_s: float = 0.0  # motor (simulated) time advanced meanwhile
    fell_behind_s: float = 0.0  # real time the motors' clock was let fall behind by (beyond MAX_LAG_S)
    held_s: float = 0.0  # real time the engine waited for a host behind it (lockstep)

    @property
    def lag_s(self) -> float:
        """How far the motors' clock is behind real time now."""
        return self.wall_s - self.motor_s


class EngineRunner:
    """Steps an engine in real time behind a link, from its own thread or process.

    The engine runs in chunks of `chunk` seconds of motor time towards the wall clock. When it
    cannot keep up, its clock is let fall behind instead of racing to catch up (a stack on
    simulated time then simply runs slower); `pacing` counts by how much. Nothing is skipped.

    With `lockstep` (s of motor time, > 0) the engine also never runs further than that ahead of the
    host's last packet, as a simulator behind a controller does (PX4's and Gazebo's lockstep): a
    host that a busy machine holds back slows the motors' clock to its pace instead of finding, when
    it comes back, that the rover drove on unattended for a tenth of a second. A host silent for
    FREE_RUN_AFTER_S of real time (none yet, or stopped) lets the engine run free.

    `priority` > 0 asks SCHED_FIFO for the thread (the fake bus's motors: their firmware is a
    processor of its own that host load never slows); without it (or refused) the thread runs at
    `nice`: a simulated rover's physics at ENGINE_NICE, so that on a busy machine it falls behind first.
    """

    def __init__(self, engine, link: MotorLink, chunk: float, clock=time.monotonic, lockstep: float = 0.0,
                 priority: int = 0, nice: int = ENGINE_NICE):
        if not chunk > 0.0:
            raise ValueError(f"chunk must be positive, got {chunk!r}")
        if not (lockstep == 0.0 or lockstep >= chunk):
            raise ValueError(f"lockstep must be 0 (off) or at least the chunk {chunk} s, got {lockstep!r}")
        self.engine, self.link, self.chunk, self._clock = engine, link, float(chunk), clock
        self.lockstep = float(lockstep)
        self.priority, self.nice = check_priority(priority), int(nice)
        self.on_step = None  # called with the motors' clock after every chunk (from this thread)
        self.pacing = Pacing()
        self._inputs_seen = 0
        self._lock = threading.Lock()  # held only while stepping: readers of the engine use it

    @property
    def lock(self) -> threading.Lock:
        """Hold it to read the engine's state from another thread (e.g. a ROS node's timer)."""
        return self._lock

    def run(self, stop: threading.Event) -> None:
        """Step until `stop`, the thread first scheduled as `priority` and `nice` say: a simulated
        rover's physics lowers its own (no privilege needed), so when the machine is busy the
        processes that answer the bus and drive the rover go first and the physics falls behind,
        which a stack on simulated time absorbs."""
        if not (self.priority and request_fifo(self.priority).granted) and self.nice:
            with contextlib.suppress(OSError, AttributeError):
                os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), self.nice)
        wall0 = self._clock()
        start = anchor = self.engine.time  # motor time the wall clock is measured from
        with self._lock:
            self._inputs_seen = couple(self.engine, self.link, start, self._inputs_seen)
        while not stop.is_set():
            behind = anchor + (self._clock() - wall0) - self.engine.time
            if behind > MAX_LAG_S:  # cannot keep real time: the clock falls behind, and says so
                self.pacing.fell_behind_s += behind - MAX_LAG_S
                anchor -= behind - MAX_LAG_S
                behind = MAX_LAG_S
            if behind < self.chunk:
                time.sleep(self.chunk - behind)
                continue
            if self._held():
                self.pacing.held_s += self.chunk / 2
                time.sleep(self.chunk / 2)
                continue
            with self._lock:
                self._inputs_seen = couple(self.engine, self.link, self.engine.time + self.chunk,
                                           self._inputs_seen)
            if self.on_step is not None:
                self.on_step(self.engine.time)
            self.pacing.wall_s = self._clock() - wall0
            self.pacing.motor_s = self.engine.time - start

    def _held(self) -> bool:
        """Lockstep: is the next chunk more than the lead ahead of a host that is still talking?"""
        if not self.lockstep:
            return False
        contact_clock, contact_wall = self.link.last_contact()
        if not contact_wall or time.monotonic() - contact_wall > FREE_RUN_AFTER_S:
            return False
        return self.engine.time + self.chunk > contact_clock + self.lockstep
