"""Stand-in `supervisor`: ticks_ms() wrapping at 2**29 like CircuitPython's."""

import time


def ticks_ms():
    return time.ticks_ms() & ((1 << 29) - 1)
