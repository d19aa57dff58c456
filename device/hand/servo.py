"""Hobby-servo driver: angle (deci-degrees) -> pulse width (us), slew-limited.

Each servo has calibrated end-points (pulse at 0 and at 180 degrees, within
500..2500 us, either order) and a travel `SERVO_MIN_DD..SERVO_MAX_DD`. The
driver never computes a pulse outside the servo's calibrated range, moves at
most `SERVO_SLEW_DDPS * hop` per update, and recomputes every servo's pulse
(`pulse`) on every update. It writes nothing: `device.hand.motion.Motion` is the
only code that writes the pulses to the HAL (every update, so the last
position stays refreshed: a hobby servo without pulses goes limp; the HAL
turns the pulse into 50 Hz PWM with an integer duty). `start(posture)` puts
the hand straight to the given posture: at power up the real position is
unknown, so there is nothing to slew from.
"""

from array import array

try:
    from device.hand.servo_viper import slew_pulses as _slew_pulses
except (ImportError, SyntaxError):     # CPython, or a port without viper
    _slew_pulses = None


def slew_step_dd(slew_ddps, hop_us):
    """Deci-degrees one update (hop `hop_us`) may move a servo slewing at
    `slew_ddps` deci-degrees per second (at least 1)."""
    return max(1, (slew_ddps * (hop_us // 10) + 50000) // 100000)


class Servos:
    """The hand's servos. Attributes (array('i'), per servo): `pos` commanded
    angle, `target` angle control asks for (both deci-degrees), `pulse` the
    last pulse written (us), `lo`/`hi` travel (deci-degrees)."""

    def __init__(self, hal, cfg, hop_us):
        n = len(cfg.SERVO_NAMES)
        if hal.servos < n:
            raise ValueError("HAL has %d servo outputs, the hand needs %d" % (hal.servos, n))
        if not 10 <= hop_us <= 500000:
            raise ValueError("hop_us %r outside 10..500000 us" % (hop_us,))
        self.n = n
        self.p0 = array("i", cfg.SERVO_PULSE_0_US)
        self.p180 = array("i", cfg.SERVO_PULSE_180_US)
        self.pmin = array("i", [min(a, b) for a, b in zip(cfg.SERVO_PULSE_0_US, cfg.SERVO_PULSE_180_US)])
        self.pmax = array("i", [max(a, b) for a, b in zip(cfg.SERVO_PULSE_0_US, cfg.SERVO_PULSE_180_US)])
        self.lo = array("i", cfg.SERVO_MIN_DD)
        self.hi = array("i", cfg.SERVO_MAX_DD)
        # deci-degrees per update at the slew ceiling (at least 1); < 2**30 for
        # slew <= 20000 deci-deg/s and hop <= 500000 us
        self.step_max = array("i", [slew_step_dd(s, hop_us) for s in cfg.SERVO_SLEW_DDPS])
        self.pos = array("i", cfg.SAFE_POSTURE_DD)
        self.target = array("i", cfg.SAFE_POSTURE_DD)
        self.pulse = array("i", bytes(4 * n))
        self.started = False
        # the tables in one array for the viper twin of `update` (device/hand/servo_viper.py),
        # used only if all are >= 0 (fixed after construction)
        tab = [n]
        for t in (self.lo, self.hi, self.p0, self.p180, self.pmin, self.pmax, self.step_max):
            tab.extend(t)
        self._tab = array("i", tab)
        self._fast = _slew_pulses if min(tab) >= 0 else None

    def pulse_of(self, i, angle_dd):
        """Pulse (us) for servo `i` at `angle_dd`, clamped to travel and end-points."""
        if angle_dd < self.lo[i]:
            angle_dd = self.lo[i]
        elif angle_dd > self.hi[i]:
            angle_dd = self.hi[i]
        p0 = self.p0[i]
        d = self.p180[i] - p0
        if d >= 0:
            p = p0 + (d * angle_dd + 900) // 1800
        else:
            p = p0 - ((-d) * angle_dd + 900) // 1800
        if p < self.pmin[i]:
            p = self.pmin[i]
        elif p > self.pmax[i]:
            p = self.pmax[i]
        return p

    def start(self, posture_dd):
        """Go to `posture_dd` (one angle per servo, inside the travel) at once."""
        for i in range(self.n):
            a = posture_dd[i]
            if not self.lo[i] <= a <= self.hi[i]:
                raise ValueError("start posture: servo %d angle %d outside %d..%d deci-degrees"
                                 % (i, a, self.lo[i], self.hi[i]))
        for i in range(self.n):
            self.pos[i] = posture_dd[i]
            self.target[i] = posture_dd[i]
        self.started = True
        self.refresh()

    def set_target(self, i, angle_dd):
        """Ask servo `i` to move to `angle_dd` (clamped to its travel)."""
        if angle_dd < self.lo[i]:
            angle_dd = self.lo[i]
        elif angle_dd > self.hi[i]:
            angle_dd = self.hi[i]
        self.target[i] = angle_dd

    def hold(self):
        """Stop where they are: every target becomes the commanded position."""
        for i in range(self.n):
            self.target[i] = self.pos[i]

    def update(self):
        """Move each servo toward its target by at most one slew step and
        recompute every pulse. Call once per window."""
        if not self.started:
            raise RuntimeError("servos: refresh before start(): no safe posture commanded yet")
        pos = self.pos
        target = self.target
        fast = self._fast
        if fast is not None:        # the same integers, all servos in one viper call
            fast(self._tab, pos, target, self.pulse)
            return
        step_max = self.step_max
        for i in range(self.n):
            p = pos[i]
            d = target[i] - p
            s = step_max[i]
            if d > s:
                d = s
            elif d < -s:
                d = -s
            pos[i] = p + d
        self.refresh()

    def refresh(self):
        """Recompute the pulse of every servo at its commanded position (the same
        integers as `pulse_of`, with the per-servo tables held in locals)."""
        if not self.started:
            raise RuntimeError("servos: refresh before start(): no safe posture commanded yet")
        pos = self.pos
        pulse = self.pulse
        lo = self.lo
        hi = self.hi
        p0s = self.p0
        p180s = self.p180
        pmin = self.pmin
        pmax = self.pmax
        for i in range(self.n):
            a = pos[i]
            if a < lo[i]:
                a = lo[i]
            elif a > hi[i]:
                a = hi[i]
            p0 = p0s[i]
            d = p180s[i] - p0
            if d >= 0:
                p = p0 + (d * a + 900) // 1800
            else:
                p = p0 - ((-d) * a + 900) // 1800
            if p < pmin[i]:
                p = pmin[i]
            elif p > pmax[i]:
                p = pmax[i]
            pulse[i] = p

    def release(self):
        """No pulses (every `pulse` 0: the servos go limp once written) and no
        commanded posture until the next `start`."""
        for i in range(self.n):
            self.pulse[i] = 0
        self.started = False
