"""Viper twin of `device.hand.servo.Servos.update`'s arithmetic (identical integers;
definitions and units in that module): one slew step toward each target, then
the pulse of every servo at its new position, for all servos in one call. The
HAL writes are `device.hand.motion.Motion`'s. MicroPython only:
importing this on CPython raises ImportError, on a port without viper a SyntaxError.

`tab` (array('i')): n, then n each of lo, hi, p0, p180, pmin, pmax, step_max.
Used only when every table value is >= 0 (`Servos` checks): ptr32 loads are
unsigned on 64-bit ports, so the angles (any value inside +/-2**30, even
outside the travel) are sign-extended from bit 31 by hand.
"""

import micropython


@micropython.viper
def slew_pulses(tab, pos, target, pulse):
    t = ptr32(tab)
    ps = ptr32(pos)
    tg = ptr32(target)
    pu = ptr32(pulse)
    n = int(t[0])
    i = 0
    while i < n:
        p = int(ps[i])
        if (p >> 31) & 1:
            p = 0 - ((0 - p) & 0x3FFFFFFF)
        d = int(tg[i])
        if (d >> 31) & 1:
            d = 0 - ((0 - d) & 0x3FFFFFFF)
        d = d - p
        s = int(t[1 + 6 * n + i])           # step_max
        if d > s:
            d = s
        elif d < 0 - s:
            d = 0 - s
        a = p + d
        ps[i] = a
        if a < int(t[1 + i]):               # lo
            a = int(t[1 + i])
        elif a > int(t[1 + n + i]):         # hi
            a = int(t[1 + n + i])
        p0 = int(t[1 + 2 * n + i])
        d = int(t[1 + 3 * n + i]) - p0      # p180 - p0
        if d >= 0:
            p = p0 + (d * a + 900) // 1800
        else:
            p = p0 - ((0 - d) * a + 900) // 1800
        if p < int(t[1 + 4 * n + i]):       # pmin
            p = int(t[1 + 4 * n + i])
        elif p > int(t[1 + 5 * n + i]):     # pmax
            p = int(t[1 + 5 * n + i])
        pu[i] = p
        i += 1
