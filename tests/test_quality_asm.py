"""The inline-Thumb and viper signal-quality figures (`device/safety/quality_asm.py`,
`device/safety/quality_viper.py`, `device/safety/quality_measure_viper.py`) equal the definition (`device.safety.quality_ref.measure`) on
every target where they exist, heap locked: short and long windows, 12- and
16-bit spans, noise, full-scale square waves, flat signals, ramps and a slow
wander of small steps, hops shorter than and equal to the window, both flat-run
references (P_RUN_REF), every configuration inside the bounds
`device.model.load_quality` checks."""

import pytest

from mpy import kernel_impls, run_micropython

CASES = r"""
from array import array
from micropython import heap_lock, heap_unlock
from device.safety import quality as Q
try:
    from device.safety import quality_asm as A
except (ImportError, SyntaxError, AttributeError):
    A = None
print("asm", A is not None, A is not None and Q.IMPLS[Q.DEFAULT] is A.measure)
V = Q.measure_impls().get("viper")
measure_ref = Q.measure_impls()["python"]


def case(n, h, span, kind, ref):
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
        elif kind == 4:
            buf[i] = max(0, span - i * 53)              # falling ramp
        else:
            t = (i // 3) % 80                           # slow wander: steps of 0-1, range 40
            buf[i] = span // 2 + (t if t < 40 else 80 - t) - 20
    p = array("i", bytes(4 * Q.P_SIZE))
    hn = h if h < n - 1 else n - 2
    p[Q.P_N], p[Q.P_STRIDE], p[Q.P_CH], p[Q.P_HOP] = n, stride, ch, h
    p[Q.P_K50], p[Q.P_K60] = Q.notch_k(50, 2000), Q.notch_k(60, 2000)
    p[Q.P_TDEN] = hn * hn - 1 if hn > 1 else 1
    p[Q.P_WDEN] = n * n - 1
    p[Q.P_WSHIFT] = Q.window_shift(n, span)
    p[Q.P_RUN_REF] = ref
    want = array("i", bytes(4 * Q.NSTAT * ch))
    got = array("i", bytes(4 * Q.NSTAT * ch))
    vip = array("i", bytes(4 * Q.NSTAT * ch))
    heap_lock()
    try:
        measure_ref(buf, 2, p, want)
        if A is not None:
            A.measure(buf, 2, p, got)
        if V is not None:
            V(buf, 2, p, vip)
    finally:
        heap_unlock()
    print(n, h, span, kind, (got == want) if A is not None else None, min(want), max(want), ref,
          vip == want, want[Q.S_RUN])


for n, h, span in ((3, 1, 4095), (4, 2, 65535), (5, 3, 4095), (100, 32, 4095), (128, 64, 4095),
                   (128, 64, 65535), (128, 128, 4095), (1024, 64, 65535), (1024, 256, 4095)):
    assert 16 * h * span < 1 << 30 and 2 * h * h * span < 1 << 30
    for kind in range(6):
        for ref in (Q.RUN_REF_PREV, Q.RUN_REF_FIRST):
            case(n, h, span, kind, ref)
"""


@pytest.mark.mcu
def test_asm_quality_figures_equal_the_definition_heap_locked(mcu):
    lines = run_micropython(CASES).strip().splitlines()
    asm = "asm" in kernel_impls(mcu)
    assert lines[0] == "asm %s %s" % (asm, asm)        # and it is the default where it exists
    assert len(lines) == 1 + 9 * 6 * 2
    negative = 0
    runs = {}
    for ln in lines[1:]:
        cols = ln.split()
        assert cols[4] == ("True" if asm else "None"), ln
        assert cols[8] == "True", ln                      # viper (every MicroPython target here)
        negative += int(cols[5]) < 0
        runs[tuple(cols[:4]) + (cols[7],)] = int(cols[9])
    assert negative >= 2          # falling ramps give negative slopes
    # the two references differ where they should: the wander's small steps chain into one
    # window-long run from the previous sample, but leave the first sample's +/-2 band fast
    assert runs[("128", "64", "4095", "5", "0")] == 129 and runs[("128", "64", "4095", "5", "1")] < 16
    assert runs[("128", "64", "4095", "1", "0")] == runs[("128", "64", "4095", "1", "1")] == 2  # no step is flat


# `judge` (the rules on the measured figures): the viper twin equals the
# definition on random figures and limits around each rule's threshold, with
# and without limits, fresh and running baselines, heap locked; the definition
# gives the same integers as under CPython.
JUDGE = r"""
from array import array
try:
    from micropython import heap_lock, heap_unlock
except ImportError:
    heap_lock = heap_unlock = lambda: None
from device.safety import quality as Q
JI = Q.judge_impls()
impls = sorted(JI)
print("impls", " ".join(impls), Q.JUDGE_DEFAULT)
ch = 3
seed = 11
def rnd(m):
    global seed
    seed = (seed * 1103515245 + 12345) & 0x7FFFFFFF
    return (seed >> 8) % m
reasons = {}
for case in range(400):
    st0 = array("i", bytes(4 * Q.NSTAT * ch))
    lim = array("i", bytes(4 * Q.NLIM * ch))
    for c in range(ch):
        o = c * Q.NSTAT
        k = c * Q.NLIM
        for i in range(Q.NSTAT):
            st0[o + i] = rnd(3000)
        st0[o + Q.S_TREND] = rnd(4000) - 2000
        st0[o + Q.S_WTREND] = rnd(4000) - 2000
        for i in range(Q.NLIM):
            lim[k + i] = rnd(3000)
        lim[k + Q.L_RUN_MAX] = rnd(3000) if case % 5 else 5000
        lim[k + Q.L_DIFF_MIN] = rnd(600) if case % 3 else 0
    bl0 = array("i", [rnd(3000) for _ in range(ch)])
    clipped = array("i", [rnd(130) for _ in range(ch)])
    row = []
    for impl in impls:
        st = array("i", st0)
        bl = array("i", bl0)
        jp = array("i", bytes(4 * Q.J_SIZE))
        jp[Q.J_CH], jp[Q.J_HN], jp[Q.J_CLIP], jp[Q.J_FLAT] = ch, 64, 120 + case % 20, 1500
        jp[Q.J_FRESH] = case % 7 == 0
        jp[Q.J_LIM] = case % 4 != 0
        heap_lock()
        try:
            bad = JI[impl](st, bl, lim, clipped, jp)
        finally:
            heap_unlock()
        row.append((bad, jp[Q.J_REASON], list(st), list(bl)))
    print("same" if all(r == row[0] for r in row) else "DIFF %d" % case, row[0][0], row[0][1], sum(row[0][2]) + sum(row[0][3]))
"""


@pytest.mark.mcu
def test_viper_judge_equals_the_definition(mcu):
    import subprocess
    import sys
    from mpy import ROOT, mpy_env
    lines = run_micropython(JUDGE).strip().splitlines()
    assert lines[0] == "impls python viper viper"
    env = dict(mpy_env())
    env["PYTHONPATH"] = str(ROOT)
    ref = subprocess.run([sys.executable, "-c", JUDGE], capture_output=True, text=True, cwd=ROOT, env=env,
                         check=True).stdout.strip().splitlines()
    assert ref[0] == "impls python python"
    assert len(lines) == len(ref) == 401
    seen = set()
    for got, want in zip(lines[1:], ref[1:]):
        assert got.startswith("same "), got
        assert got.split()[1:] == want.split()[1:], (got, want)
        seen.add(int(want.split()[2]))
    assert seen == set(range(7))          # every reason (and none) occurs
