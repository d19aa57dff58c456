"""Per-window cost of the control stage the calibration adds: `device.hand.gate.Gate`
(rest gate over 3 channels + per-class confidence threshold) and the
`device.hand.control.Smoother` it feeds, beside the Smoother alone.

    micropython benchmarks/control_bench.py      (or python benchmarks/control_bench.py)

Prints mean microseconds per window over REPS windows (fastest of RUNS runs) and the heap growth
(MicroPython: 0 bytes means nothing is allocated per window), then one JSON line.
"""

import sys

if "." not in sys.path:
    sys.path.append(".")

import gc
import json

from device.hand.control import Smoother
from device.hand.gate import Gate

from bench_hal import ticks_diff, ticks_us

REPS = 20000
RUNS = 5            # the fastest of RUNS runs is reported (the machine is shared)
ACT = ([10, 12, 9], [400, 30, 20], [20, 900, 10], [30, 20, 1200])
CLS = bytes([0, 1, 2, 3, 4, 1, 1, 2, 0, 3])


def _time(step):
    gc.collect()
    m0 = gc.mem_free() if hasattr(gc, "mem_free") else None
    t0 = ticks_us()
    for i in range(REPS):
        step(i)
    dt = ticks_diff(ticks_us(), t0)
    m1 = gc.mem_free() if hasattr(gc, "mem_free") else None
    return dt / REPS, (m0 - m1) if m0 is not None else None


def main():
    g = Gate(5, 0, (0, 8192, 9830, 11469, 13107), (160, 180, 200), True)
    sm = Smoother(5, 0, 7, 3, 0)
    sm2 = Smoother(5, 0, 5, 2, 8192)

    def both(i):
        sm.step(g.step(CLS[i % 10], 9000 + (i & 1023) * 7, ACT[i & 3], sm.out), 16384)

    def gate(i):
        g.step(CLS[i % 10], 9000 + (i & 1023) * 7, ACT[i & 3])

    def smoother(i):
        sm2.step(CLS[i % 10], 9000 + (i & 1023) * 7)

    def loop(i):
        CLS[i % 10]
        ACT[i & 3]

    def best(f):
        runs = [_time(f) for _ in range(RUNS)]
        return min(r[0] for r in runs), max(r[1] or 0 for r in runs) if runs[0][1] is not None else None

    base, _ = best(loop)
    res = {}
    for name, f in (("gate", gate), ("smoother", smoother), ("gate+smoother", both)):
        us, alloc = best(f)
        res[name] = {"us": us - base, "alloc_bytes": alloc}
        print("%-14s %6.2f us per window (loop overhead %.2f us subtracted), heap growth %s bytes"
              % (name, us - base, base, alloc))
    print(json.dumps(res))


main()
