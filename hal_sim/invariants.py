"""Safety invariants the simulator checks on every servo write of the device.

`SlewChecker` sees each pulse the device commands (`SimHAL.servo_pulse_us`,
and the HIL bridge applying T_ACTUATORS): converted back to deci-degrees with
the hand's calibration, no commanded angle may change by more than the
servo's slew step per window (`SERVO_SLEW_DDPS` x hop, as `device.hand.servo`
computes it, plus 1 deci-degree for pulse rounding) between two consecutive
non-zero pulses, whatever happens in between: a reset, a PWM gap (0 = no
pulses, the servo limp), a mode change, a HIL run. The very first pulse a
servo ever gets is exempt (first boot: nothing was commanded before).

Every checker made is registered with a strong reference (a World that a
test dropped, held only by a local variable, is still checked);
`tests/conftest.py` calls `check_all()` after each test, which fails on any
violation of any checker made since `forget_all()`, so every simulator run
in the test suite is checked. A test that makes a jump on purpose clears
that checker's `violations` itself. `python benchmarks/faults.py` reports
`max_step_deg` from it.
"""

from device import config, hand_config

_MADE = []              # every SlewChecker since the last forget_all(), strongly held


def step_dd(slew_ddps, hop_us):
    """The device's slew step per window (deci-degrees), as device.hand.servo."""
    return max(1, (slew_ddps * (hop_us // 10) + 50000) // 100000)


class SlewChecker:
    """Per-servo check of commanded steps; `violations` lists (servo, from_dd,
    to_dd) beyond the step, `max_step_dd` the largest step seen."""

    def __init__(self, cfg=hand_config, fs=config.FS_HZ, hop=config.HOP):
        n = len(cfg.SERVO_NAMES)
        hop_us = hop * 1000000 // fs
        self.p0 = list(cfg.SERVO_PULSE_0_US)
        self.p180 = list(cfg.SERVO_PULSE_180_US)
        self.allowed_dd = [step_dd(s, hop_us) + 1 for s in cfg.SERVO_SLEW_DDPS]
        self.last_dd = [None] * n
        self.max_step_dd = [0.0] * n
        self.violations = []
        self.writes = 0
        _MADE.append(self)

    def angle_dd(self, i, pulse_us):
        return (pulse_us - self.p0[i]) * 1800.0 / (self.p180[i] - self.p0[i])

    def write(self, i, pulse_us):
        self.writes += 1
        if pulse_us <= 0 or i >= len(self.last_dd):
            return                      # no pulses: the servo is limp, nothing commanded
        a = self.angle_dd(i, pulse_us)
        last = self.last_dd[i]
        self.last_dd[i] = a
        if last is None:
            return                      # first pulse ever (first boot)
        d = abs(a - last)
        if d > self.max_step_dd[i]:
            self.max_step_dd[i] = d
        if d > self.allowed_dd[i]:
            self.violations.append((i, round(last), round(a)))

    @property
    def max_step_deg(self):
        return max(self.max_step_dd) / 10.0


def live_checkers():
    """Every checker made since the last `forget_all()` (alive or not elsewhere)."""
    return list(_MADE)


def forget_all():
    del _MADE[:]


class InvariantViolation(AssertionError):
    """A commanded servo step beyond the slew step, seen by a SlewChecker."""


def check_all():
    """Raise InvariantViolation naming the first violations of every checker
    made since `forget_all()` that saw one; then forget them all (either way)."""
    bad = [c.violations[:5] for c in _MADE if c.violations]
    n = len(_MADE)
    forget_all()
    if bad:
        raise InvariantViolation("servo commands jumped by more than the slew step (%d of %d checkers): %r"
                                 % (len(bad), n, bad))
    return n
