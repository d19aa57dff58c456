"""Viper twin of `device.dsp.network.mlp` (identical outputs; definitions, units and
layout are in that module). Signed int16 weights are loaded unsigned and
sign-extended by hand; biases are offset-binary, so no load depends on the
sign behaviour of ptr16/ptr32 on the board.
"""

import micropython
from micropython import const

_BIAS = const(0x20000000)       # config.BIAS_OFFSET (tests/test_network.py checks it)

from device.dsp.luts import EXP_Q14, LOG2_Q8, TANH_Q12


@micropython.viper
def mlp(m, feats, out) -> int:
    d = ptr32(m.dims)
    w = ptr16(m.w16)
    b = ptr32(m.b32)
    z = ptr16(m.z16)
    fv = ptr32(feats)
    o32 = ptr32(out)
    th = ptr16(TANH_Q12)
    ex = ptr16(EXP_Q14)
    lq = ptr16(LOG2_Q8)
    nf = int(d[0])
    nh = int(d[1])
    nk = int(d[2])
    lg = int(d[3])
    f1 = int(d[4])
    f2 = int(d[5])
    i = 0
    while i < nf:
        u = int(fv[i])
        if lg:
            x = u + 1
            bb = 0                      # floor(log2 x) by binary search
            t = x
            if t >= 0x10000:
                t = t >> 16
                bb += 16
            if t >= 0x100:
                t = t >> 8
                bb += 8
            if t >= 0x10:
                t = t >> 4
                bb += 4
            if t >= 4:
                t = t >> 2
                bb += 2
            if t >= 2:
                bb += 1
            if bb >= 7:
                mant = (x >> (bb - 7)) & 127
            else:
                mant = (x << (7 - bb)) & 127
            u = (bb << 8) + int(lq[mant])
        pre = int(w[i])
        t = u >> pre
        if t > 32767:
            t = 32767
        off = (int(w[nf + i]) ^ 0x8000) - 0x8000
        mul = (int(w[2 * nf + i]) ^ 0x8000) - 0x8000
        t = ((t - off) * mul) >> 8
        if t > 32767:
            t = 32767
        elif t < -32767:
            t = -32767
        z[i] = t
        i += 1
    k = 3 * nf
    j = 0
    while j < nh:
        acc = int(b[j]) - _BIAS
        i = 0
        while i < nf:
            wv = (int(w[k]) ^ 0x8000) - 0x8000
            zv = (int(z[i]) ^ 0x8000) - 0x8000
            acc += wv * zv
            k += 1
            i += 1
        a = acc >> f1
        neg = 0
        if a < 0:
            neg = 1
            a = 0 - a
        ti = a >> 7
        if ti >= 256:
            y = int(th[256])
        else:
            y0 = int(th[ti])
            y = y0 + (((int(th[ti + 1]) - y0) * (a & 127)) >> 7)
        if neg:
            y = 0 - y
        z[nf + j] = y
        j += 1
    best = 0
    lmax = 0
    o = 0
    while o < nk:
        acc = int(b[nh + o]) - _BIAS
        j = 0
        while j < nh:
            wv = (int(w[k]) ^ 0x8000) - 0x8000
            hv = (int(z[nf + j]) ^ 0x8000) - 0x8000
            acc += wv * hv
            k += 1
            j += 1
        o32[o] = acc
        o32[nk + 1 + o] = (acc >> (8 + f2)) + _BIAS
        if o == 0 or acc > lmax:
            lmax = acc
            best = o
        o += 1
    sh = 8 + f2
    qmax = (lmax >> sh) + _BIAS
    tot = 0
    o = 0
    while o < nk:
        g = qmax - int(o32[nk + 1 + o])
        if g < 256:
            tot += int(ex[g])
        o += 1
    o32[nk] = (int(ex[0]) << 14) // tot
    return best
