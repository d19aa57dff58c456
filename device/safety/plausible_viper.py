"""Viper twin of `device.safety.plausible.scan` (identical outputs; see that module
for the rules, units and slot layouts: the numbers here are its P_*, PL_*
and REASON_* constants and device.safety.quality's NSTAT = 12, S_DIFF = 0,
S_MAINS = 2; tests/test_plausible.py compares the twins). MicroPython only:
importing this on CPython raises ImportError, on a port without viper a
SyntaxError. Every word it loads is non-negative (MU offset-binary), the
z inputs are sign-extended from 16 bits; every division has non-negative
operands, so it matches //.
"""

import micropython


@micropython.viper
def scan(buf, base: int, feats, z, qst, lim, pp) -> int:
    s16 = ptr16(buf)
    f32 = ptr32(feats)
    z16 = ptr16(z)
    q32 = ptr32(qst)
    l32 = ptr32(lim)
    p = ptr32(pp)
    ch = int(p[0])
    stride = int(p[1])
    n = int(p[2])
    h = int(p[3])
    nin = int(p[4])
    hn = h
    if hn > n - 2:
        hn = n - 2
    bad = -1
    why = 0
    most = 0
    c = 0
    while c < ch:
        b = base + c * stride
        e = b + n
        hb = e - h
        if hb < b + 2:
            hb = b + 2
        k = c * 6
        sl = int(l32[k + 2])
        sp = 0
        i = hb
        while i < e:
            dd = int(s16[i]) - 2 * int(s16[i - 1]) + int(s16[i - 2])
            if dd < 0:
                dd = 0 - dd
            if dd > sl:
                sp += 1
            i += 1
        if sp > most:
            most = sp
        if bad < 0:
            a = int(f32[nin + c])
            dif = int(q32[c * 12])
            if dif < 0x40000:
                wh = (dif << 12) // (hn * a + 1)
            else:
                wh = dif // (((hn * a) >> 12) + 1)
            r = 0
            if a > int(l32[k]):
                r = 7
            elif a < int(l32[k + 1]) or wh > int(l32[k + 5]):
                r = 8
            elif sp >= 4:
                r = 9
            elif int(q32[c * 12 + 2]) < int(l32[k + 3]) and a >= int(l32[k + 4]):
                r = 10
            if r != 0:
                bad = c
                why = r
        c += 1
    p[13] = most
    best = 256
    j = int(p[8])
    a = 0
    while a < ch:
        ba = base + a * stride + n
        da = int(q32[a * 12])
        bo = a + 1
        while bo < ch:
            bb = base + bo * stride + n
            s = 0
            i = hn
            while i > 0:
                g = (int(s16[ba - i]) - int(s16[ba - i - 1])) - (int(s16[bb - i]) - int(s16[bb - i - 1]))
                if g < 0:
                    g = 0 - g
                s += g
                i -= 1
            den = da + int(q32[bo * 12])
            if s < 0x400000:
                r = (s << 8) // (den + 1)
            else:
                r = s // ((den >> 8) + 1)
            if r < best:
                best = r
            if bad < 0 and r < int(l32[j]):
                bad = bo
                why = 11
            j += 1
            bo += 1
        a += 1
    p[12] = best
    cls = int(p[7]) - 1
    p[11] = 0
    if cls >= 0:
        cb = int(p[9])
        nout = int(p[6])
        o = cb + cls * nin
        si = cb + nout * nin + cls * nin
        d = 0
        top = -1
        arg = 0
        i = 0
        while i < nin:
            e = ((int(z16[i]) ^ 0x8000) - 0x8000) - (int(l32[o + i]) - 32768)
            if e < 0:
                e = 0 - e
            if e > 32767:
                e = 32767
            u = (e * int(l32[si + i])) >> 12
            if u > 255:
                u = 255
            if u > top:
                top = u
                arg = i
            d += u * u
            i += 1
        p[11] = d
        if bad < 0 and d > int(l32[cb + 2 * nout * nin + cls]):
            bad = arg // int(p[5])
            why = 12
    p[10] = why
    return bad
