"""Simulated time: sample counts -> microseconds, and optional real-time pacing.

The world's time is the number of EMG samples produced so far; `us_of(n, fs)`
converts it (integer microseconds). `TICKS_PERIOD` is MicroPython's
`time.ticks_us` wrap (2**30). `Pacer` makes a run follow the wall clock
(speed 1.0 = real time, 2.0 = twice as fast); without one the simulation
runs as fast as the host allows.
"""

import time

TICKS_PERIOD = 1 << 30


def us_of(samples, fs):
    """Microseconds at sample index `samples` (integer, floor)."""
    return samples * 1000000 // fs


def ticks_us(t_us):
    """`time.ticks_us()`-style wrapped value of a microsecond count."""
    return t_us & (TICKS_PERIOD - 1)


class Pacer:
    """Sleeps so that simulated seconds keep pace with wall seconds / speed."""

    def __init__(self, speed=1.0):
        if not speed > 0:
            raise ValueError("real-time speed must be > 0, got %r" % (speed,))
        self.speed = float(speed)
        self._t0 = None
        self.late_s = 0.0          # worst lag behind the wall clock seen

    def wait(self, sim_seconds):
        now = time.perf_counter()
        if self._t0 is None:
            self._t0 = now - sim_seconds / self.speed
        due = self._t0 + sim_seconds / self.speed
        if due > now:
            time.sleep(due - now)
        else:
            self.late_s = max(self.late_s, now - due)
