"""Viper twin of `device.safety.quality.judge` (identical outputs; see that module
for the definition, units and parameter layouts; the slot numbers here are
its S_*, L_*, J_* and REASON_* constants: tests/test_quality_asm.py compares
the twins; `measure`'s is `device.safety.quality_measure_viper`). MicroPython
only: importing this on CPython raises ImportError, on a port without viper
a SyntaxError.

|v| = (v ^ (v >> 30)) - (v >> 30) for |v| < 2**30; >> is arithmetic (floor)
like Python's; every division has non-negative operands, so it matches //.
"""

import micropython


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
    why = 0
    o = 0
    c = 0
    while c < int(j[0]):                    # J_CH
        mean = int(o32[o + 4])              # S_MEAN
        if int(j[4]):                       # J_FRESH
            b = mean
        else:
            b = int(b32[c])
        step = mean - b
        if step < 0:
            step = 0 - step
        b += (mean - b) >> 3                # BASE_SHIFT
        b32[c] = b
        md = ((int(o32[o]) << 4) // int(j[1])) + 16     # S_DIFF, J_HN
        o32[o + 5] = step                   # S_STEP
        o32[o + 7] = (step << 4) // md      # S_STEP_R
        t = int(o32[o + 8])                 # S_TREND
        nt = (t >> 31) & 1
        if nt:
            t = (0 - t) & 0x3FFFFFFF
        o32[o + 9] = (t << 4) // md         # S_TREND_R
        t = int(o32[o + 10])                # S_WTREND
        nw = (t >> 31) & 1
        if nw:
            t = (0 - t) & 0x3FFFFFFF
        o32[o + 11] = (t << 4) // md        # S_WTREND_R
        r = 0
        if int(c32[c]) >= int(j[2]):        # J_CLIP
            r = 1                           # REASON_RAIL
        elif int(j[5]) == 0:                # J_LIM
            if int(o32[o + 3]) < int(j[3]):  # S_ABS < J_FLAT
                r = 2                       # REASON_CONTACT
        else:
            k = c * 12                      # NLIM
            t = b - int(l32[k + 6])         # L_LEVEL_Q4
            if t < 0:
                t = 0 - t
            o32[o + 6] = t                  # S_DRIFT
            if int(o32[o]) < int(l32[k]):   # S_DIFF < L_DIFF_MIN
                r = 2
            elif int(o32[o + 1]) > int(l32[k + 1]):                 # S_RUN > L_RUN_MAX
                r = 3                                               # REASON_DROPOUT
            elif int(o32[o + 2]) < int(l32[k + 2]) and int(o32[o]) > int(l32[k + 3]):
                r = 4                                               # REASON_MAINS
            elif step > int(l32[k + 4]) and int(o32[o + 7]) > int(l32[k + 5]):
                r = 5                                               # REASON_STEP
            elif t > int(l32[k + 7]):                               # S_DRIFT > L_DRIFT_Q4
                r = 6                                               # REASON_DRIFT
            else:
                t = int(o32[o + 8])
                if nt:
                    t = (0 - t) & 0x3FFFFFFF
                if t > int(l32[k + 8]) and int(o32[o + 9]) > int(l32[k + 9]):
                    r = 6
                else:
                    t = int(o32[o + 10])
                    if nw:
                        t = (0 - t) & 0x3FFFFFFF
                    if t > int(l32[k + 10]) and int(o32[o + 11]) > int(l32[k + 11]) and nt == nw:
                        r = 6               # both slopes the same sign
        if r != 0 and bad < 0:
            bad = c
            why = r
        o += 12                             # NSTAT
        c += 1
    j[6] = why                              # J_REASON
    return bad
