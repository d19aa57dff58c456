"""Viper twin of `device.hand.control.Hand.update` (identical integers and targets;
definitions and units in that module): every servo's target held, then the
force limit, the speed fraction and the slew-limited step toward the action's
goal, in one call. MicroPython only: importing this on CPython raises
ImportError, on a port without viper a SyntaxError.

`hand_update(tab, st, action, forces, q, pos, target, lim)`:
`tab` (array('i')): close_step, open_step, wrist_step, OPEN_DD[0..1],
CLOSED_DD[0..1], WRIST_CW_DD, WRIST_CCW_DD, GRIP_FORCE_LIMIT_MN,
GRIP_SLOW_MN, slow Q8, the slew step of servos 0..2, servos n; `q` the speed
fraction (Q8, already clamped to 0..SPEED_MAX_Q8 by `Hand.update`); `st`
(array('i')) out: limited (0/1), speed fraction Q8; `lim` (array('i')): the
servos' lo[0..n-1] then hi[0..n-1]. `Hand` uses it only when every table
value is in 0..2**22 (every product with q below 2**30); forces and angles
(any value inside +/-2**30) are sign-extended from bit 31 by hand: ptr32
loads are unsigned on 64-bit ports.
"""

import micropython


@micropython.viper
def hand_update(tab, st, action: int, forces, q: int, pos, target, lim):
    t = ptr32(tab)
    s = ptr32(st)
    fo = ptr32(forces)
    ps = ptr32(pos)
    tg = ptr32(target)
    n = int(t[15])
    i = 0
    while i < n:                # hold: every target is the commanded position
        tg[i] = ps[i]
        i += 1
    top = 0
    nf = int(len(forces))
    r = 0
    while r < nf:
        f = int(fo[r])
        if (f >> 31) & 1:
            f = 0 - ((0 - f) & 0x3FFFFFFF)
        if f > top:
            top = f
        r += 1
    if action != 2:             # ACTION_CLOSE
        s[0] = 0
    elif top >= int(t[9]):
        s[0] = 1
    s[1] = q
    first = 0                   # servos first.. first + count - 1 move toward t[goal + j]
    count = 0
    goal = 0
    step = 0
    if action == 1:             # ACTION_OPEN: thumb and fingers
        count = 2
        goal = 3
        step = int(t[1]) * q >> 8
    elif action == 2:           # ACTION_CLOSE
        if not s[0]:
            if top >= int(t[10]):
                if q > 256:     # near the limit: never faster than the configured speed
                    q = 256
                q = q * int(t[11]) >> 8
            count = 2
            goal = 5
            step = int(t[0]) * q >> 8
    elif action == 3 or action == 4:    # ACTION_CW / ACTION_CCW: the wrist
        first = 2
        count = 1
        goal = 7 if action == 3 else 8
        step = int(t[2]) * q >> 8
    if step < 1:
        step = 1
    lm = ptr32(lim)
    j = 0
    while j < count:            # `Hand._toward` + `Servos.set_target`
        i = first + j
        p = int(ps[i])
        if (p >> 31) & 1:
            p = 0 - ((0 - p) & 0x3FFFFFFF)
        sp = step
        m = int(t[12 + i])      # the servo's slew step
        if sp > m:
            sp = m
        g = int(t[goal + j])
        if g > p:
            p = p + sp if p + sp < g else g
        elif g < p:
            p = p - sp if p - sp > g else g
        if p < int(lm[i]):
            p = int(lm[i])
        elif p > int(lm[n + i]):
            p = int(lm[n + i])
        tg[i] = p
        j += 1
