"""Boot-only half of `device.hand_config`: `Config` (what `hand_config.Config`
returns) and `check(cfg)` (through `hand_config.check`, when an App is built):
validate a hand configuration (the module or a `Config`); raises ValueError
naming the field. Its own module so a board compiling device/ from .py
forgets it after boot (`device.board_main.build`)."""

from device.hand_config import _TUPLES


class Config:
    """`device.hand_config` with some values replaced (`hand_config.Config`)."""

    def __init__(self, base=None, **overrides):
        import device.hand_config as mod
        src = base if base is not None else mod
        for name in dir(mod):
            if name[:1].isupper() and name != "Config":
                setattr(self, name, getattr(src, name))
        for name in overrides:
            if not hasattr(mod, name) or not name[:1].isupper():
                raise ValueError("hand_config: unknown field %s" % name)
            setattr(self, name, overrides[name])


def _bad(name, value, why):
    raise ValueError("hand_config.%s = %r: %s" % (name, value, why))


def _ints(cfg, name, n):
    v = getattr(cfg, name)
    if not isinstance(v, tuple) or len(v) != n:
        _bad(name, v, "must be a tuple of %d values" % n)
    for x in v:
        if not isinstance(x, int):
            _bad(name, v, "must hold integers")
    return v


def _int(cfg, name, lo, hi):
    v = getattr(cfg, name)
    if not isinstance(v, int) or not lo <= v <= hi:
        _bad(name, v, "must be an integer in %d..%d" % (lo, hi))
    return v


def check(cfg):
    """Validate a configuration (module or Config); raises ValueError naming the field."""
    for name in _TUPLES:
        if not hasattr(cfg, name):
            raise ValueError("hand_config: missing field %s" % name)
    n = len(cfg.SERVO_NAMES)
    if n != 3:
        _bad("SERVO_NAMES", cfg.SERVO_NAMES, "the hand has 3 servos (thumb, fingers, wrist)")
    lo_us = _int(cfg, "PULSE_LIMIT_MIN_US", 500, 2500)
    hi_us = _int(cfg, "PULSE_LIMIT_MAX_US", lo_us + 1, 2500)
    _int(cfg, "SERVO_PERIOD_US", hi_us + 1, 100000)
    p0 = _ints(cfg, "SERVO_PULSE_0_US", n)
    p1 = _ints(cfg, "SERVO_PULSE_180_US", n)
    for i in range(n):
        for name, v in (("SERVO_PULSE_0_US", p0[i]), ("SERVO_PULSE_180_US", p1[i])):
            if not lo_us <= v <= hi_us:
                _bad(name, v, "servo %d end-point outside %d..%d us" % (i, lo_us, hi_us))
        if p0[i] == p1[i]:
            _bad("SERVO_PULSE_180_US", p1, "servo %d end-points are equal" % i)
    amin = _ints(cfg, "SERVO_MIN_DD", n)
    amax = _ints(cfg, "SERVO_MAX_DD", n)
    for i in range(n):
        if not 0 <= amin[i] < amax[i] <= 1800:
            _bad("SERVO_MAX_DD", amax, "servo %d travel %d..%d not inside 0..1800" % (i, amin[i], amax[i]))
    slew = _ints(cfg, "SERVO_SLEW_DDPS", n)
    for i in range(n):
        if not 1 <= slew[i] <= 20000:
            _bad("SERVO_SLEW_DDPS", slew, "servo %d slew must be 1..20000 deci-deg/s" % i)
    for name in ("OPEN_DD", "CLOSED_DD"):
        v = _ints(cfg, name, 2)
        for i in range(2):
            if not amin[i] <= v[i] <= amax[i]:
                _bad(name, v, "%s angle outside its travel %d..%d" % (cfg.SERVO_NAMES[i], amin[i], amax[i]))
    for i in range(2):
        if cfg.OPEN_DD[i] == cfg.CLOSED_DD[i]:
            _bad("CLOSED_DD", cfg.CLOSED_DD, "%s open and closed are equal" % cfg.SERVO_NAMES[i])
    for name in ("WRIST_CW_DD", "WRIST_CCW_DD"):
        _int(cfg, name, amin[2], amax[2])
    if cfg.WRIST_CW_DD == cfg.WRIST_CCW_DD:
        _bad("WRIST_CW_DD", cfg.WRIST_CW_DD, "equals WRIST_CCW_DD")
    post = _ints(cfg, "SAFE_POSTURE_DD", n)
    for i in range(n):
        if not amin[i] <= post[i] <= amax[i]:
            _bad("SAFE_POSTURE_DD", post, "%s outside its travel %d..%d" % (cfg.SERVO_NAMES[i], amin[i], amax[i]))
    for name, sv in (("CLOSE_SPEED_DDPS", 1), ("OPEN_SPEED_DDPS", 1), ("WRIST_SPEED_DDPS", 2)):
        v = _int(cfg, name, 1, 20000)
        idx = (0, 1) if sv == 1 else (2,)
        for i in idx:
            if v > slew[i]:
                _bad(name, v, "faster than servo %s's slew ceiling %d" % (cfg.SERVO_NAMES[i], slew[i]))
    if not isinstance(cfg.CLASS_ACTIONS, dict):
        _bad("CLASS_ACTIONS", cfg.CLASS_ACTIONS, "must be a dict name -> ACTION_*")
    for k in cfg.CLASS_ACTIONS:
        if cfg.CLASS_ACTIONS[k] not in (0, 1, 2, 3, 4):
            _bad("CLASS_ACTIONS", k, "action must be one of ACTION_STOP..ACTION_CCW")
    _int(cfg, "PROPORTIONAL", 0, 1)
    _int(cfg, "PROP_MIN_PCT", 1, 100)
    vn = _int(cfg, "VOTE_N", 1, 32)
    _int(cfg, "ONSET_K", 1, vn)
    _int(cfg, "CONF_MIN_Q14", 0, 16384)
    _int(cfg, "HOLD_EXIT_REST_WINDOWS", 1, 1000)
    _int(cfg, "CLIP_MAX_PCT", 1, 100)
    _int(cfg, "FLAT_MAD_Q4", 0, 1 << 20)
    nr = len(cfg.REGION_NAMES)
    if not 1 <= nr <= 8:
        _bad("REGION_NAMES", cfg.REGION_NAMES, "1..8 regions")
    rs = _ints(cfg, "REGION_SERVO", nr)
    for v in rs:
        if v not in (0, 1):
            _bad("REGION_SERVO", rs, "a region belongs to the thumb (0) or fingers (1) servo")
    fs = _int(cfg, "FSR_CAL_FULL_SCALE", 1, 65535)
    cc = getattr(cfg, "FSR_CAL_COUNTS")
    if not isinstance(cc, tuple) or len(cc) < 2:
        _bad("FSR_CAL_COUNTS", cc, "needs at least 2 points")
    cf = _ints(cfg, "FSR_CAL_MN", len(cc))
    _ints(cfg, "FSR_CAL_COUNTS", len(cc))
    for i in range(len(cc)):
        if not 0 <= cc[i] <= fs:
            _bad("FSR_CAL_COUNTS", cc, "point %d outside 0..%d" % (i, fs))
        if not 0 <= cf[i] <= 100000:
            _bad("FSR_CAL_MN", cf, "point %d outside 0..100000 mN" % i)
        if i and cc[i] <= cc[i - 1]:
            _bad("FSR_CAL_COUNTS", cc, "must rise strictly (point %d)" % i)
        if i and cf[i] < cf[i - 1]:
            _bad("FSR_CAL_MN", cf, "must not fall (point %d)" % i)
        if i and (cf[i] - cf[i - 1]) * (cc[i] - cc[i - 1]) >= 1 << 30:
            _bad("FSR_CAL_MN", cf, "segment %d too steep for 32-bit interpolation" % i)
    fmax = cf[-1]
    c_on = _int(cfg, "FORCE_CONTACT_MN", 1, fmax)
    _int(cfg, "FORCE_RELEASE_MN", 0, c_on)
    _int(cfg, "FORCE_FEEDBACK_MAX_MN", c_on + 1, fmax)
    lim = _int(cfg, "GRIP_FORCE_LIMIT_MN", c_on, fmax)
    _int(cfg, "GRIP_SLOW_MN", 0, lim)
    _int(cfg, "GRIP_SLOW_PCT", 1, 100)
    _int(cfg, "GRIP_RELIEF_MAX_DD", 0, 1800)
    m0 = _int(cfg, "MOTOR_MIN_MV", 1, 5000)
    _int(cfg, "MOTOR_MAX_MV", m0, 5000)
    _int(cfg, "MOTOR_KICK_MV", m0, 5000)
    _int(cfg, "MOTOR_KICK_MS", 0, 1000)
    _int(cfg, "WDT_TIMEOUT_MS", 1000, 8000)        # rp2's WDT tops out at 8.3 s
    _int(cfg, "DEADLINE_HOPS", 2, 64)
    _int(cfg, "LOSS_WEIGHT", 1, 64)
    _int(cfg, "LOSS_HOLD_SCORE", 1, 4096)
    ht = _int(cfg, "HOST_TIMEOUT_MS", 100, 60000)
    if ht >= cfg.WDT_TIMEOUT_MS:
        _bad("HOST_TIMEOUT_MS", ht, "must be shorter than WDT_TIMEOUT_MS %d" % cfg.WDT_TIMEOUT_MS)
    _int(cfg, "HIL_DRIVES_SERVOS", 0, 1)
    _int(cfg, "POSTURE_SETTLE_WINDOWS", 1, 1000)
    _int(cfg, "POSTURE_SAVE_MIN_DD", 1, 1800)
    _int(cfg, "POSTURE_SAVE_MIN_S", 0, 3600)
    mv = _int(cfg, "POSTURE_MOVING_SAVE_DD", 0, 1800)
    if 0 < mv < 100:
        _bad("POSTURE_MOVING_SAVE_DD", mv, "0 (off) or 100..1800: below 10 degrees it writes flash in "
             "nearly every window of a movement")
    _int(cfg, "FSR_OPEN_MAX_COUNTS", -1, 4095)
    _int(cfg, "FSR_OPEN_WINDOWS", 1, 1000)
    return cfg
