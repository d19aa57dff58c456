"""Viper twin of `device.safety.quality.judge` (identical outputs; see that module
for the definition, units and parameter layouts; the slot numbers here are
its S_*, L_*, J_* and REASON_* constants, named below with a leading
underscore: tests/test_quality_asm.py compares the twins; `measure`'s is `device.safety.quality_measure_viper`). MicroPython
only: importing this on CPython raises ImportError, on a port without viper
a SyntaxError.

|v| = (v ^ (v >> 30)) - (v >> 30) for |v| < 2**30; >> is arithmetic (floor)
like Python's; every division has non-negative operands, so it matches //.
"""

import micropython
from micropython import const

# slot numbers and codes of the definition (`device.safety.quality`, the same
# names without the underscore; tests/test_twin_names.py checks the values)
_S_DIFF = const(0)
_S_RUN = const(1)
_S_MAINS = const(2)
_S_ABS = const(3)
_S_MEAN = const(4)
_S_STEP = const(5)
_S_DRIFT = const(6)
_S_STEP_R = const(7)
_S_TREND = const(8)
_S_TREND_R = const(9)
_S_WTREND = const(10)
_S_WTREND_R = const(11)
_NSTAT = const(12)
_J_CH = const(0)
_J_HN = const(1)
_J_CLIP = const(2)
_J_FLAT = const(3)
_J_FRESH = const(4)
_J_LIM = const(5)
_J_REASON = const(6)
_L_DIFF_MIN = const(0)
_L_RUN_MAX = const(1)
_L_MAINS_Q8 = const(2)
_L_MAINS_DIFF = const(3)
_L_STEP_Q4 = const(4)
_L_STEP_R_Q4 = const(5)
_L_LEVEL_Q4 = const(6)
_L_DRIFT_Q4 = const(7)
_L_TREND = const(8)
_L_TREND_R_Q4 = const(9)
_L_WTREND = const(10)
_L_WTREND_R_Q4 = const(11)
_NLIM = const(12)
_BASE_SHIFT = const(3)
_REASON_OK = const(0)
_REASON_RAIL = const(1)
_REASON_CONTACT = const(2)
_REASON_DROPOUT = const(3)
_REASON_MAINS = const(4)
_REASON_STEP = const(5)
_REASON_DRIFT = const(6)


@micropython.viper
def judge(st, bl, lim, clipped, jp) -> int:
    # Every load is non-negative (limits are validated 0.., baselines and figures are
    # counts) except S_TREND and S_WTREND: ptr32 loads are unsigned on 64-bit ports,
    # so their sign is bit 31 ((t >> 31) & 1) and |t| = (0 - t) & (2**30 - 1) (|t| < 2**30).
    o32 = ptr32(st)
    b32 = ptr32(bl)
    l32 = ptr32(lim)
    c32 = ptr32(clipped)
    j = ptr32(jp)
    bad = -1
    why = _REASON_OK
    o = 0
    c = 0
    while c < int(j[_J_CH]):
        mean = int(o32[o + _S_MEAN])
        if int(j[_J_FRESH]):
            b = mean
        else:
            b = int(b32[c])
        step = mean - b
        if step < 0:
            step = 0 - step
        b += (mean - b) >> _BASE_SHIFT
        b32[c] = b
        md = ((int(o32[o + _S_DIFF]) << 4) // int(j[_J_HN])) + 16
        o32[o + _S_STEP] = step
        o32[o + _S_STEP_R] = (step << 4) // md
        t = int(o32[o + _S_TREND])
        nt = (t >> 31) & 1
        if nt:
            t = (0 - t) & 0x3FFFFFFF
        o32[o + _S_TREND_R] = (t << 4) // md
        t = int(o32[o + _S_WTREND])
        nw = (t >> 31) & 1
        if nw:
            t = (0 - t) & 0x3FFFFFFF
        o32[o + _S_WTREND_R] = (t << 4) // md
        r = _REASON_OK
        if int(c32[c]) >= int(j[_J_CLIP]):
            r = _REASON_RAIL
        elif int(j[_J_LIM]) == 0:
            if int(o32[o + _S_ABS]) < int(j[_J_FLAT]):
                r = _REASON_CONTACT
        else:
            k = c * _NLIM
            t = b - int(l32[k + _L_LEVEL_Q4])
            if t < 0:
                t = 0 - t
            o32[o + _S_DRIFT] = t
            if int(o32[o + _S_DIFF]) < int(l32[k + _L_DIFF_MIN]):
                r = _REASON_CONTACT
            elif int(o32[o + _S_RUN]) > int(l32[k + _L_RUN_MAX]):
                r = _REASON_DROPOUT
            elif int(o32[o + _S_MAINS]) < int(l32[k + _L_MAINS_Q8]) and int(o32[o + _S_DIFF]) > int(l32[k + _L_MAINS_DIFF]):
                r = _REASON_MAINS
            elif step > int(l32[k + _L_STEP_Q4]) and int(o32[o + _S_STEP_R]) > int(l32[k + _L_STEP_R_Q4]):
                r = _REASON_STEP
            elif t > int(l32[k + _L_DRIFT_Q4]):
                r = _REASON_DRIFT
            else:
                t = int(o32[o + _S_TREND])
                if nt:
                    t = (0 - t) & 0x3FFFFFFF
                if t > int(l32[k + _L_TREND]) and int(o32[o + _S_TREND_R]) > int(l32[k + _L_TREND_R_Q4]):
                    r = _REASON_DRIFT
                else:
                    t = int(o32[o + _S_WTREND])
                    if nw:
                        t = (0 - t) & 0x3FFFFFFF
                    if t > int(l32[k + _L_WTREND]) and int(o32[o + _S_WTREND_R]) > int(l32[k + _L_WTREND_R_Q4]) and nt == nw:
                        r = _REASON_DRIFT   # both slopes the same sign
        if r != _REASON_OK and bad < 0:
            bad = c
            why = r
        o += _NSTAT
        c += 1
    j[_J_REASON] = why
    return bad
