"""Viper twin of `device.dsp.features_fd.fd8` (identical outputs; definition,
block-floating-point scaling and bounds are in that module). int16 scratch
and twiddles are loaded unsigned and sign-extended by hand."""

import micropython
from micropython import const

# compile-time copies for viper; tests/test_features_fd.py checks they equal features_fd's
_BFP_LIMIT = const(13560)       # features_fd.BFP_LIMIT
_POWER_MAX = const(0x3FFFFFFF)  # features_fd.POWER_MAX


@micropython.viper
def fd8(buf, base: int, plan, out):
    s16 = ptr16(buf)
    q = ptr32(plan.p)
    rev = ptr16(plan.rev)
    tw = ptr16(plan.tw)
    re = ptr16(plan.re)
    im = ptr16(plan.im)
    bins = ptr16(plan.bins)
    o32 = ptr32(out)
    n = int(q[0])
    stride = int(q[1])
    ch = int(q[2])
    pre = int(q[3])
    top = uint(int(q[4]) - 1)      # x is at a rail iff uint(x - 1) >= top
    half = n >> 1
    c = 0
    while c < ch:
        b = base + c * stride
        s = 0
        r = 0
        i = b
        while i < b + n:
            x = int(s16[i])
            s += x
            if uint(x - 1) >= top:
                r += 1
            i += 1
        m = s // n
        ab = 0
        i = 0
        while i < n:
            d = int(s16[b + int(rev[i])]) - m
            g = d >> 30
            ab += (d ^ g) - g
            re[i] = d >> pre
            im[i] = 0
            i += 1
        e = 0
        h = 1
        while h < n:
            mx = 0
            i = 0
            while i < n:
                v = int(re[i])
                if v & 0x8000:
                    v = 0x10000 - v
                if v > mx:
                    mx = v
                v = int(im[i])
                if v & 0x8000:
                    v = 0x10000 - v
                if v > mx:
                    mx = v
                i += 1
            sh = 0
            while (mx >> sh) > _BFP_LIMIT:
                sh += 1
            if sh:
                e += sh
                i = 0
                while i < n:
                    v = (int(re[i]) ^ 0x8000) - 0x8000
                    re[i] = v >> sh
                    v = (int(im[i]) ^ 0x8000) - 0x8000
                    im[i] = v >> sh
                    i += 1
            step = half // h
            start = 0
            while start < n:
                k = 0
                j = start
                while j < start + h:
                    cw = (int(tw[k]) ^ 0x8000) - 0x8000
                    sw = (int(tw[half + k]) ^ 0x8000) - 0x8000
                    qq = j + h
                    br = (int(re[qq]) ^ 0x8000) - 0x8000
                    bi = (int(im[qq]) ^ 0x8000) - 0x8000
                    tr = (br * cw + bi * sw + 8192) >> 14
                    ti = (bi * cw - br * sw + 8192) >> 14
                    ar = (int(re[j]) ^ 0x8000) - 0x8000
                    ai = (int(im[j]) ^ 0x8000) - 0x8000
                    re[j] = ar + tr
                    im[j] = ai + ti
                    re[qq] = ar - tr
                    im[qq] = ai - ti
                    k += step
                    j += 1
                start += 2 * h
            h = h << 1
        o = c * 8
        lim = _POWER_MAX >> (2 * e)
        qi = 0
        while qi < 8:
            k = int(bins[o + qi])
            x = (int(re[k]) ^ 0x8000) - 0x8000
            y = (int(im[k]) ^ 0x8000) - 0x8000
            pw = ((x * x) >> 1) + ((y * y) >> 1)
            if pw > lim:
                o32[o + qi] = _POWER_MAX
            else:
                o32[o + qi] = pw << (2 * e)
            qi += 1
        o32[8 * ch + c] = (ab << 4) // n
        o32[9 * ch + c] = r
        c += 1
