"""Viper twin of `device.hand.tactile.Tactile`'s arithmetic (identical integers;
definitions and units in that module): the FSR readings' forces and the
motors' voltages and duties, for all regions in one call each. The HAL reads
stay in `Tactile.sense` (same calls, same order); the writes are
`device.hand.motion.Motion`'s. MicroPython only: importing this on CPython raises ImportError, on a
port without viper a SyntaxError.

`forces_of(tab, start, raw, forces, n)`: forces of regions 0..n-1 from `raw`
(counts 0..fsr_max); `tab` (array('i')): fsr_max, full scale, bucket shift,
last point index L, then the L + 1 calibration counts and L + 1 forces;
`start` the per-bucket segment start (bytearray).
`motors(tab, forces, on, kick, mvs, duty)`: `tab`: n, f_on, f_off, f_sat,
mv_min, mv_max, mv_kick, kick_windows, supply_mv; `on`, `kick` bytearrays.
`Tactile` uses them only when every value is >= 0 and the calibration does
not fall (so every product and quotient is of non-negative terms below
2**31, as `hand_config.check` bounds them); forces (any value inside
+/-2**30) are sign-extended from bit 31 by hand: ptr32 loads are unsigned
on 64-bit ports.
"""

import micropython


@micropython.viper
def forces_of(tab, start, raw, forces, n: int):
    t = ptr32(tab)
    st = ptr8(start)
    rw = ptr32(raw)
    fo = ptr32(forces)
    fmax = int(t[0])
    full = int(t[1])
    sh = int(t[2])
    last = int(t[3])
    c = 4                       # t[c + j]: calibration count j
    f = 5 + last                # t[f + j]: its force
    c0 = int(t[c])
    clast = int(t[c + last])
    r = 0
    while r < n:
        k = int(rw[r]) * full // fmax
        if k <= c0:
            fo[r] = t[f]
        elif k >= clast:
            fo[r] = t[f + last]
        else:
            j = int(st[k >> sh])
            while k > int(t[c + j]):
                j += 1
            a = int(t[c + j - 1])
            b = int(t[f + j - 1])
            fo[r] = b + (int(t[f + j]) - b) * (k - a) // (int(t[c + j]) - a)
        r += 1


@micropython.viper
def motors(tab, forces, on, kick, mvs, duty):
    t = ptr32(tab)
    fo = ptr32(forces)
    o = ptr8(on)
    kk = ptr8(kick)
    mv_ = ptr32(mvs)
    du = ptr32(duty)
    n = int(t[0])
    f_on = int(t[1])
    f_off = int(t[2])
    f_sat = int(t[3])
    mv_min = int(t[4])
    mv_max = int(t[5])
    mv_kick = int(t[6])
    kw = int(t[7])
    supply = int(t[8])
    r = 0
    while r < n:
        fr = int(fo[r])
        if (fr >> 31) & 1:
            fr = 0 - ((0 - fr) & 0x3FFFFFFF)
        if fr < (f_off if o[r] else f_on):
            mv = 0
        elif fr >= f_sat:
            mv = mv_max
        elif fr <= f_on:
            mv = mv_min
        else:
            mv = mv_min + (mv_max - mv_min) * (fr - f_on) // (f_sat - f_on)
        if mv == 0:
            o[r] = 0
            kk[r] = 0
        else:
            if not o[r]:
                o[r] = 1
                kk[r] = kw
            if kk[r]:
                kk[r] = kk[r] - 1
                if mv < mv_kick:
                    mv = mv_kick
        mv_[r] = mv
        du[r] = mv * 65535 // supply
        r += 1
