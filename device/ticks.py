"""`ticks_diff(a, b)` for microsecond clocks that wrap at 2**30.

MicroPython's `time.ticks_diff` where it exists; elsewhere (CPython,
CircuitPython) the same arithmetic for a clock that wraps at 2**30, which is
what every HAL's `ticks_us` does (hal_sim's clock, CircuitPython's HAL).
Result in -2**29 .. 2**29 - 1 us; small ints only.
"""

try:
    from time import ticks_diff
except ImportError:
    def ticks_diff(a, b):
        d = (a - b) & 0x3FFFFFFF
        if d >= 0x20000000:
            d = d - 0x20000000 - 0x20000000
        return d
