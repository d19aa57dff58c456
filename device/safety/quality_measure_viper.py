"""Viper twin of `device.safety.quality.measure` (identical outputs; see that module
for the definition, units and parameter layouts; the slot numbers here are
its S_* constants: tests/test_quality_asm.py compares the twins). Its own
module: an ARM port runs the inline-Thumb `device.safety.quality_asm.measure`
instead and never compiles this one (device/ from .py: 2 KB of heap on
microbit-py). MicroPython only: importing this on CPython raises
ImportError, on a port without viper a SyntaxError.

|v| = (v ^ (v >> 30)) - (v >> 30) for |v| < 2**30; >> is arithmetic (floor)
like Python's; every division has non-negative operands, so it matches //.
"""

import micropython


@micropython.viper
def measure(buf, base: int, p, st):
    s16 = ptr16(buf)
    q = ptr32(p)
    o32 = ptr32(st)
    n = int(q[0])
    stride = int(q[1])
    ch = int(q[2])
    h = int(q[3])
    k50 = int(q[4])
    k60 = int(q[5])
    tden = int(q[6])
    wden = int(q[7])
    wsh = int(q[8])
    first = int(q[9])                       # P_RUN_REF
    o = 0
    c = 0
    while c < ch:
        b = base + c * stride
        e = b + n
        s = 0
        i = b
        while i < e:
            s += int(s16[i])
            i += 1
        m = s // n
        hb = e - h
        if hb < b + 2:
            hb = b + 2
        ab = 0
        run = 0
        best = 0
        dif = 0
        hs = 0
        sj = 0
        r50 = 0
        r60 = 0
        wj = 0
        ws = 0
        p2 = int(s16[b]) - m
        p1 = p2
        a = p2                              # the flat run's reference
        i = b
        while i < e:
            x = int(s16[i])
            xs = x >> wsh
            wj += (i - b) * xs
            ws += xs
            d = x - m
            g = d >> 30
            ab += (d ^ g) - g
            g = d - a
            t = g >> 30
            g = (g ^ t) - t
            if g <= 2:                      # FLAT_STEP
                run += 1
                if run > best:
                    best = run
                if first == 0:
                    a = d
            else:
                run = 0
                a = d
            if i >= hb:
                g = d - p1
                t = g >> 30
                g = (g ^ t) - t
                dif += g
                hs += x
                sj += (i - hb) * x
                w = d + p2
                r = w - ((k50 * p1) >> 12)
                t = r >> 30
                r50 += (r ^ t) - t
                r = w - ((k60 * p1) >> 12)
                t = r >> 30
                r60 += (r ^ t) - t
            p2 = p1
            p1 = d
            i += 1
        hn = e - hb
        if r60 < r50:
            r50 = r60
        o32[o] = dif
        if best:
            o32[o + 1] = best + 1
        else:
            o32[o + 1] = 0
        if r50 < 0x1000000:
            o32[o + 2] = (r50 << 5) // ((dif >> 3) + 1)
        else:
            o32[o + 2] = r50 // ((dif >> 8) + 1)
        o32[o + 3] = ab
        o32[o + 4] = (hs << 4) // hn
        t = 2 * sj - (hn - 1) * hs
        if t < 0:
            o32[o + 8] = 0 - (6 * (0 - t)) // tden
        else:
            o32[o + 8] = (6 * t) // tden
        t = 2 * wj - (n - 1) * ws
        if t < 0:
            o32[o + 10] = 0 - (((6 * (0 - t)) // wden) << wsh)
        else:
            o32[o + 10] = ((6 * t) // wden) << wsh
        o += 12                             # NSTAT
        c += 1
