"""When a motor took its reading: its Realtime Tick mapped onto the host's clock.

Why: the host receives a reading late by however long it was scheduled late, which on a busy
machine varies by tens of milliseconds; stamped on arrival, successive readings are misspaced and
odometry integrates the wrong dt. Every XM430 reports its own millisecond clock (Realtime Tick,
wrapping at 32.768 s) with the reading, so the spacing is exact on the motor's clock; what is left
is the offset to the host's clock, which is the reading's latency plus a constant. Its smallest
value over a short window is the latency of an undelayed reading: stamp = tick + that minimum.
The window forgets, so a drifting motor crystal (50 ppm: 0.05 ms per second) or a host clock that
slows (simulated time) is followed.
"""

from __future__ import annotations

from collections import deque

WRAP_S = 32.768  # the Realtime Tick counts milliseconds modulo 32768
WINDOW_S = 5.0  # s of host time over which the smallest offset is taken
RESET_S = 1.0  # a reading whose stamp strays this far from the host's clock starts the mapping afresh


class TickClock:
    """One motor's tick -> host time. Reset on reboot (the tick restarts)."""

    def __init__(self, window: float = WINDOW_S):
        self.window = window
        self.reset()

    def reset(self) -> None:
        self._last: float | None = None  # last tick [s], unwrapped
        self._offsets: deque[tuple[float, float]] = deque()  # (host time, offset), offsets increasing

    def stamp(self, tick_ms: int, host_now: float) -> float:
        """The host time at which the reading with this tick was taken."""
        tick = tick_ms * 1e-3
        if self._last is not None:  # between readings the tick only moves on: smaller means it went round
            tick += self._last - self._last % WRAP_S
            if tick < self._last:
                tick += WRAP_S
        self._last = tick
        offset = host_now - tick
        # Windowed minimum: drop entries no smaller than this one, then those older than the window.
        while self._offsets and self._offsets[-1][1] >= offset:
            self._offsets.pop()
        self._offsets.append((host_now, offset))
        while self._offsets[0][0] < host_now - self.window:
            self._offsets.popleft()
        stamped = tick + self._offsets[0][1]
        if abs(stamped - host_now) > RESET_S:  # a jump of either clock: begin again from this reading
            self.reset()
            return self.stamp(tick_ms, host_now)
        return stamped
