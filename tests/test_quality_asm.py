"""The inline-Thumb signal-quality figures (`device/quality_asm.py`) equal the
definition (`device.quality.measure`) on every target where it exists, heap
locked: short and long windows, 12- and 16-bit spans, noise, full-scale
square waves, flat signals and ramps, hops shorter than and equal to the
window, every configuration inside the bounds `device.model.load_quality` checks."""

import pytest

from mpy import kernel_impls, run_micropython

CASES = r"""
from array import array
from micropython import heap_lock, heap_unlock
from device import quality as Q
try:
    from device import quality_asm as A
except (ImportError, SyntaxError, AttributeError):
    A = None
print("asm", A is not None, A is not None and Q.IMPLS[Q.DEFAULT] is A.measure)


def case(n, h, span, kind):
    ch = 3 if n <= 256 else 1
    stride = n + 5
    buf = array("H", bytes(2 * (ch * stride + 4)))
    seed = n * 31 + span + kind
    for i in range(len(buf)):
        seed = (seed * 1103 + 12345) & 0x7FFFF
        if kind == 0:
            buf[i] = (seed >> 2) % (span + 1)           # rail-to-rail noise
        elif kind == 1:
            buf[i] = span if i % 2 else 0               # full-scale Nyquist square wave
        elif kind == 2:
            buf[i] = span // 2 + seed % 5 - 2           # flat (+-2 counts)
        elif kind == 3:
            buf[i] = min(span, i * 37)                  # rising ramp into the rail
        else:
            buf[i] = max(0, span - i * 53)              # falling ramp
    p = array("i", bytes(4 * Q.P_SIZE))
    hn = h if h < n - 1 else n - 2
    p[Q.P_N], p[Q.P_STRIDE], p[Q.P_CH], p[Q.P_HOP] = n, stride, ch, h
    p[Q.P_K50], p[Q.P_K60] = Q.notch_k(50, 2000), Q.notch_k(60, 2000)
    p[Q.P_TDEN] = hn * hn - 1 if hn > 1 else 1
    p[Q.P_WDEN] = n * n - 1
    p[Q.P_WSHIFT] = Q.window_shift(n, span)
    want = array("i", bytes(4 * Q.NSTAT * ch))
    got = array("i", bytes(4 * Q.NSTAT * ch))
    heap_lock()
    try:
        Q.measure(buf, 2, p, want)
        if A is not None:
            A.measure(buf, 2, p, got)
    finally:
        heap_unlock()
    print(n, h, span, kind, (got == want) if A is not None else None, min(want), max(want))


for n, h, span in ((3, 1, 4095), (4, 2, 65535), (5, 3, 4095), (100, 32, 4095), (128, 64, 4095),
                   (128, 64, 65535), (128, 128, 4095), (1024, 64, 65535), (1024, 256, 4095)):
    assert 16 * h * span < 1 << 30 and 2 * h * h * span < 1 << 30
    for kind in range(5):
        case(n, h, span, kind)
"""


@pytest.mark.mcu
def test_asm_quality_figures_equal_the_definition_heap_locked(mcu):
    lines = run_micropython(CASES).strip().splitlines()
    asm = "asm" in kernel_impls(mcu)
    assert lines[0] == "asm %s %s" % (asm, asm)        # and it is the default where it exists
    assert len(lines) == 1 + 9 * 5
    negative = 0
    for ln in lines[1:]:
        cols = ln.split()
        assert cols[4] == ("True" if asm else "None"), ln
        negative += int(cols[5]) < 0
    assert negative >= 2          # falling ramps give negative slopes
