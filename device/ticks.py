"""`ticks_diff(a, b)` for microsecond clocks that wrap at 2**30 (or at any
multiple of it: MicroPython's `time.ticks_us` wraps at 2**30 on 32-bit
ports and 2**62 on the 64-bit unix port; hal_sim's clock, `StreamHAL` and
the CircuitPython HAL wrap at 2**30). Result in -2**29 .. 2**29 - 1 us;
small ints only, allocation-free.
"""


def ticks_diff(a, b):
    d = (a - b) & 0x3FFFFFFF
    if d >= 0x20000000:
        d = d - 0x20000000 - 0x20000000
    return d
