"""A hobby servo (SG90/MG90S class) as the hand's joints see it.

- Input: a pulse of `pulse_us` every 20 ms (50 Hz). The servo samples the
  pulse at each frame; a new width takes effect at the next frame.
- Pulse -> target angle by the servo's end-points (`pulse_0_us` at 0 deg,
  `pulse_180_us` at 180 deg, linear); pulses outside 500..2500 us and targets
  outside the mechanical travel are counted as limit violations (the horn
  stops at the mechanical stop).
- Speed limit `SPEED_DPS` (0.15 s per 60 degrees = 400 deg/s, no load).
- Dead band `DEAD_BAND_US` (4 us): a resting servo ignores errors smaller
  than that; once moving it goes all the way to the target.
- Without pulses for more than `LIMP_FRAMES` frames the servo goes limp: no
  holding torque, so a load (an object being squeezed) pushes it back.
- Load: the caller gives `load(angle)` -> (contact angle, stiffness N/deg) or
  None; the servo then settles where its proportional drive (stall force
  `stall_n`, reached at `STALL_ERR_DEG` of error) balances the load.
Angles are degrees (float), time seconds.
"""

PERIOD_US = 20000           # 50 Hz frame
PULSE_MIN_US = 500          # electrical range of the servo
PULSE_MAX_US = 2500
SPEED_DPS = 400.0           # 60 deg / 0.15 s
DEAD_BAND_US = 4.0
LIMP_FRAMES = 2             # frames without a pulse before the servo lets go
STALL_ERR_DEG = 8.0         # position error at which the drive reaches stall force
BACKDRIVE_DPS = 120.0       # how fast a squeezed object pushes a limp finger back
LIMIT_TOL_DEG = 0.25        # tolerance on the mechanical-travel check (pulse rounding)


class Servo:
    """One servo. `angle` (deg) is where the horn is, `target` where it is
    driven to (None while limp), `violations` counts out-of-range commands:
    each new pulse width (one that differs from the frame before) outside
    500..2500 us or whose angle lies outside the travel `lo_deg..hi_deg`."""

    def __init__(self, name, pulse_0_us=500.0, pulse_180_us=2500.0, lo_deg=0.0, hi_deg=180.0,
                 angle=90.0, closing=+1, stall_n=10.0):
        if pulse_0_us == pulse_180_us:
            raise ValueError("servo %s: end-points are equal (%r us)" % (name, pulse_0_us))
        if not 0.0 <= lo_deg < hi_deg <= 180.0:
            raise ValueError("servo %s: travel %r..%r deg not inside 0..180" % (name, lo_deg, hi_deg))
        self.name = name
        self.p0 = float(pulse_0_us)
        self.p180 = float(pulse_180_us)
        self.lo = float(lo_deg)
        self.hi = float(hi_deg)
        self.angle = min(max(float(angle), self.lo), self.hi)
        self.closing = 1 if closing >= 0 else -1    # sign of angle change that presses a load
        self.stall_n = float(stall_n)
        self.kp = self.stall_n / STALL_ERR_DEG
        self.dead_band_deg = DEAD_BAND_US * 180.0 / abs(self.p180 - self.p0)
        self.pulse_us = 0            # width the PWM output sends now (0 = none)
        self.latched_us = 0          # width the servo read at the last frame
        self.target = None
        self.missing = LIMP_FRAMES + 1
        self.moving = False
        self.violations = 0
        self.frames = 0
        self._last_p = None

    @property
    def limp(self):
        return self.missing > LIMP_FRAMES

    def angle_of(self, pulse_us):
        return (pulse_us - self.p0) * 180.0 / (self.p180 - self.p0)

    def set_pulse(self, pulse_us):
        """What the PWM output sends from now on (us; 0 = no pulses)."""
        self.pulse_us = pulse_us

    def _frame(self):
        """The servo samples its input at a frame boundary."""
        self.frames += 1
        p = self.pulse_us
        self.latched_us = p
        if p <= 0:
            self.missing += 1
            if self.limp:
                self.target = None
                self.moving = False
            return
        self.missing = 0
        if p == self._last_p and self.target is not None:
            return                      # same command as the frame before
        self._last_p = p
        bad = not PULSE_MIN_US <= p <= PULSE_MAX_US
        a = self.angle_of(min(max(p, PULSE_MIN_US), PULSE_MAX_US))
        if a < self.lo - LIMIT_TOL_DEG or a > self.hi + LIMIT_TOL_DEG:
            bad = True
        if bad:
            self.violations += 1
        self.target = min(max(a, self.lo), self.hi)

    def _settle(self, target, load):
        """Angle where drive and load balance (deg)."""
        if load is None:
            return target
        contact, k = load
        pen_t = (target - contact) * self.closing
        if pen_t <= 0.0 or k <= 0.0:
            return target
        # k * pen = min(stall, kp * (pen_t - pen))
        pen = self.kp * pen_t / (k + self.kp)
        if k * pen > self.stall_n:
            pen = self.stall_n / k
        return contact + self.closing * pen

    def _move(self, dt, load):
        if dt <= 0.0:
            return
        if self.target is None:            # limp: a squeezed load pushes back
            if load is not None:
                contact, k = load
                pen = (self.angle - contact) * self.closing
                if pen > 0.0 and k > 0.0:
                    step = min(pen, BACKDRIVE_DPS * dt)
                    self.angle -= self.closing * step
            return
        goal = self._settle(self.target, load)
        err = goal - self.angle
        if not self.moving and abs(err) <= self.dead_band_deg:
            return
        step = SPEED_DPS * dt
        if abs(err) <= step:
            self.angle = goal
            self.moving = False
        else:
            self.angle += step if err > 0 else -step
            self.moving = True
        self.angle = min(max(self.angle, self.lo), self.hi)

    def advance(self, t0_us, t1_us, load=None):
        """Run from t0_us to t1_us (integer microseconds) under `load` =
        (contact angle deg, stiffness N/deg) or None."""
        t = t0_us
        if (not self.moving and self.target is not None and self.pulse_us > 0
                and self.pulse_us == self.latched_us
                and abs(self._settle(self.target, load) - self.angle) <= self.dead_band_deg):
            # at rest on an unchanged command: frames change nothing but the count
            self.frames += t1_us // PERIOD_US - t // PERIOD_US
            return
        while True:
            nf = (t // PERIOD_US + 1) * PERIOD_US       # next frame boundary after t
            if nf > t1_us:
                self._move((t1_us - t) * 1e-6, load)
                return
            self._move((nf - t) * 1e-6, load)
            t = nf
            self._frame()

    def force(self, load):
        """Force (N) the load exerts (0 without contact)."""
        if load is None:
            return 0.0
        contact, k = load
        pen = (self.angle - contact) * self.closing
        return k * pen if pen > 0.0 else 0.0
