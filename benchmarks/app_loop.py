"""Time of the application loop's own work per window (smoothing, control,
servo refresh, FSR reads, motor duty), without the classifier: a scripted
classifier and a fake HAL stand in for them.

    micropython benchmarks/app_loop.py      (MICROPYPATH=tests/standins:.)
    python benchmarks/app_loop.py

Prints microseconds per window and the heap growth (MicroPython).
"""

import sys
import time

for p in (".", "tests/standins"):
    if p not in sys.path:
        sys.path.append(p)

from handfakes import FakeHAL, ScriptedClassifier  # noqa: E402
from device.app import App  # noqa: E402

try:
    ticks_us, ticks_diff = time.ticks_us, time.ticks_diff
except AttributeError:
    def ticks_us():
        return int(time.perf_counter() * 1e6)

    def ticks_diff(a, b):
        return a - b

WINDOWS = 2000


def main():
    hal = FakeHAL()
    hal.contact_dd[1] = 1000
    script = bytes(([0] * 10 + [2] * 60 + [0] * 10 + [3] * 40 + [4] * 40 + [1] * 40) * 20)
    app = App(hal, classifier=ScriptedClassifier(script))
    app.start()
    # fill the ring once; then each step is one window (the fake pushes no samples itself)
    while app.windows < 2:
        app.step()
    mem0 = 0
    try:
        import gc
        gc.collect()
        mem0 = gc.mem_alloc()
    except (ImportError, AttributeError):
        gc = None
    clf = app.clf
    total = 0
    for _ in range(WINDOWS):
        for _ in range(clf.model.hop):
            hal.poll()
        t0 = ticks_us()
        app.step()
        total += ticks_diff(ticks_us(), t0)
    grow = gc.mem_alloc() - mem0 if gc is not None and hasattr(gc, "mem_alloc") else None
    print("app loop (no classifier): %.1f us/window over %d windows, heap growth %s bytes, hold %s"
          % (total / WINDOWS, WINDOWS, grow, app.hold))


main()
