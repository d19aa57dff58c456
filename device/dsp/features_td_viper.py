"""Viper twins of `device.dsp.features_td` (identical outputs; see that module for
the definitions, units and parameter layout). MicroPython only: importing this
on CPython raises ImportError, on a port without viper a SyntaxError.

Only unsigned loads are used: samples are unsigned 16-bit slots, parameters
are non-negative; every value stays inside +/-2**30 on 32-bit boards.
"""

import micropython


@micropython.viper
def td3(buf, base: int, p, out):
    # pass 1: sum, rail count and waveform length; pass 2: deviations from the
    # floor mean. Both unrolled by 4 (viper spends ~6 instructions per loop
    # test on Thumb), the remainder one by one.
    # |v| = (v ^ (v >> 30)) - (v >> 30) for |v| < 2**30 on 32- and 64-bit words.
    q = ptr32(p)
    o32 = ptr32(out)
    n = int(q[0])
    stride = int(q[1])
    ch = int(q[2])
    vs = int(q[3])
    top = uint(int(q[6]) - 1)      # x is at a rail iff uint(x - 1) >= top (x = 0 wraps)
    a = ch * 3
    b0 = uint(ptr16(buf))
    o = 0
    c = 0
    while c < ch:
        s16 = ptr16(b0 + uint(base + c * stride) * 2)
        n4 = n & ~3
        s = 0
        wl = 0
        r = 0
        prev = int(s16[0])
        i = 0
        while i < n4:
            x0 = int(s16[i])
            x1 = int(s16[i + 1])
            x2 = int(s16[i + 2])
            x3 = int(s16[i + 3])
            s += x0 + x1 + x2 + x3
            if uint(x0 - 1) >= top:
                r += 1
            if uint(x1 - 1) >= top:
                r += 1
            if uint(x2 - 1) >= top:
                r += 1
            if uint(x3 - 1) >= top:
                r += 1
            d = x0 - prev
            g = d >> 30
            wl += (d ^ g) - g
            d = x1 - x0
            g = d >> 30
            wl += (d ^ g) - g
            d = x2 - x1
            g = d >> 30
            wl += (d ^ g) - g
            d = x3 - x2
            g = d >> 30
            wl += (d ^ g) - g
            prev = x3
            i += 4
        while i < n:
            x = int(s16[i])
            s += x
            if uint(x - 1) >= top:
                r += 1
            d = x - prev
            g = d >> 30
            wl += (d ^ g) - g
            prev = x
            i += 1
        m = s // n
        sq = 0
        ab = 0
        i = 0
        if vs == 0:                 # 12-bit boards: no shift in the hot loop
            while i < n4:
                d = int(s16[i]) - m
                sq += d * d
                g = d >> 30
                ab += (d ^ g) - g
                d = int(s16[i + 1]) - m
                sq += d * d
                g = d >> 30
                ab += (d ^ g) - g
                d = int(s16[i + 2]) - m
                sq += d * d
                g = d >> 30
                ab += (d ^ g) - g
                d = int(s16[i + 3]) - m
                sq += d * d
                g = d >> 30
                ab += (d ^ g) - g
                i += 4
            while i < n:
                d = int(s16[i]) - m
                sq += d * d
                g = d >> 30
                ab += (d ^ g) - g
                i += 1
        else:
            while i < n:
                d = int(s16[i]) - m
                g = d >> 30
                ab += (d ^ g) - g
                d = d >> vs
                sq += d * d
                i += 1
        o32[o] = sq // (n - 1)
        g = (ab << 4) // n
        o32[o + 1] = g
        o32[o + 2] = wl
        o32[a + c] = g
        o32[a + ch + c] = r
        o += 3
        c += 1


@micropython.viper
def hudgins4(buf, base: int, p, out):
    s16 = ptr16(buf)
    q = ptr32(p)
    o32 = ptr32(out)
    n = int(q[0])
    stride = int(q[1])
    ch = int(q[2])
    zt = int(q[4])
    st = int(q[5])
    top = uint(int(q[6]) - 1)      # x is at a rail iff uint(x - 1) >= top
    o = 0
    c = 0
    while c < ch:
        b = base + c * stride
        e = b + n
        s = 0
        r = 0
        i = b
        while i < e:
            x = int(s16[i])
            s += x
            if uint(x - 1) >= top:
                r += 1
            i += 1
        m = s // n
        ab = 0
        wl = 0
        zc = 0
        ssc = 0
        prev = int(s16[b])
        a = 0
        i = b
        while i < e:
            x = int(s16[i])
            d = x - m
            if d < 0:
                ab -= d
            else:
                ab += d
            if i > b:
                dp = prev - m
                g = x - prev
                ag = g
                if g < 0:
                    ag = 0 - g
                wl += ag
                if ((dp > 0 and d < 0) or (dp < 0 and d > 0)) and ag >= zt:
                    zc += 1
                if i > b + 1:
                    if (a > 0 and g < 0) or (a < 0 and g > 0):
                        aa = a
                        if a < 0:
                            aa = 0 - a
                        if aa >= st or ag >= st:
                            ssc += 1
                a = g
            prev = x
            i += 1
        g = (ab << 4) // n
        o32[o] = g
        o32[o + 1] = wl
        o32[o + 2] = zc
        o32[o + 3] = ssc
        o32[ch * 4 + c] = g
        o32[ch * 5 + c] = r
        o += 4
        c += 1
