"""The motion authority: the one owner of the commanded posture, and the only
code that writes servo pulses and coin-motor duty (tests/test_motion.py scans
device/ and boards/). Every path asks it: `device.app.App`, `device.link.hil`,
`device.link.stream_mode`, `device.board_main`'s boot failure. Its drivers write
nothing themselves (`device.hand.servo.Servos`: slew and pulses,
`device.hand.control.Hand`: targets, force limit; `device.hand.tactile.Tactile`).

What it enforces, in one place:
- Slew: a commanded angle moves by at most the servo's slew step per window
  (`Servos.update`); only `start` (a posture commanded at an entry, or going
  live) sets an angle directly. A servo whose pulse write raised keeps its
  angle from before the window (no late step, on hold).
- Authority: `window(action, ...)` is the only call that moves the hand
  toward a gesture's goal, and only `App` calls it, once per window of its
  own classifier (tests/test_motion.py checks the callers). Every other entry
  (`still`, `fault`, `start`, `take_posture`, `release`) stops motion where
  it is. A HIL App's Motion writes to its `device.link.hal_stream.StreamHAL`,
  which reaches the board's outputs only with hand_config HIL_DRIVES_SERVOS.
- Entry: after `start` or `begin` (boot, reset, resume, the end of a HIL
  run) the classifier moves nothing (`run` -1: every window is STOP)
  until one window whose raw class is rest at a confidence of at least
  `conf` with a clean signal (the user's muscles at rest, as the hold-exit
  rule but one window); `window` returns True then and the App forgets its
  smoothed decision. A contraction in progress at an entry is never
  continued: a fresh pipeline reads it without its onset (a held grasp
  read as a wrist movement), and any fault stops motion where it is.
- Hold: `hold`, `hold_reason`; entered by `fault(code, active)`, left only
  by the rule in `window`: HOLD_EXIT_REST_WINDOWS windows in a row whose raw
  class is rest at a confidence of at least `conf` (hand_config
  CONF_MIN_Q14, raised by the weights' calibrated rest threshold) with a
  clean signal; a low-confidence window is never rest here. While on hold
  nothing moves (the grip relief below waits for the hold to end); `active`:
  the motors keep following the FSRs in this hold (a signal hold).
- Grip force at every entry: `start`, `take_posture` and `begin` (resume,
  reset) arm a relief. Out of hold, once a region reads above
  GRIP_FORCE_LIMIT_MN * 6 // 5 (a grip that closing stopped at the limit
  overshoots it by one slow step's force, less than that), each window a
  region above GRIP_FORCE_LIMIT_MN backs its servo (REGION_SERVO) off toward
  OPEN_DD at the slow closing step (CLOSE_SPEED_DDPS x GRIP_SLOW_PCT, below
  the slew step), by at most GRIP_RELIEF_MAX_DD per servo, until every
  region is within the limit. The relief disarms then, when that budget is
  spent, or at the user's first movement (from then on `Hand` stops
  closing at the limit).
- No record, no opening: after `start(None)` (a boot without a valid
  posture record) no pulse is written (0: the servos are limp and stay
  where they are), and the App records nothing, until the user's first
  movement: an OPEN decision, or any other movement while no region reads
  contact (FORCE_CONTACT_MN: nothing is held, so no opening drops anything),
  after the user's rest (`run` >= 0).
  Then every servo goes live at once at the best estimate of where it is:
  a stale record's posture if the boot read one (`start(None, wake)`: it
  trails the servos by at most POSTURE_MOVING_SAVE_DD + one slew step,
  device.safety.posture), else SAFE_POSTURE_DD (relaxed, half-flexed); that
  window's step follows, as from a record.

Per window allocation-free, integers only, every value within +/-2**30.
"""

from array import array

from device import hand_config as hc
from device.hand.control import Hand
from device.hand.grip_relief import limit as _limit
from device.hand.servo import Servos
from device.hand.tactile import Tactile

_STOP = hc.ACTION_STOP
_OPEN = hc.ACTION_OPEN
_SAT = 0x3FFFFFFF


def stop(hal, regions):
    """Every coin motor off (duty 0), each write tried on its own (a board that
    failed to start: `device.board_boot.boot_failure`)."""
    for r in range(regions):
        try:
            hal.motor_duty(r, 0)
        except Exception:
            pass


class Motion:
    """See the module docstring. Attributes: `servos`, `hand`, `tactile` (the
    drivers), `hold`, `hold_reason`, `active`, `run` (exit-rule windows so
    far; -1: no rest of the user since the last entry), `conf` (Q14),
    `action` (last applied), `relief` (array('i'):
    deci-degrees left for thumb and fingers, armed, started)."""

    def __init__(self, hal, cfg, hop_us, rest, conf=None):
        self.hal = hal
        self.cfg = cfg
        self.servos = s = Servos(hal, cfg, hop_us)
        self.hand = Hand(cfg, s, hop_us)
        self.tactile = t = Tactile(hal, cfg, hop_us)
        self.n = s.n
        self.regions = t.n
        self.rest = rest
        self.hold = False
        self.hold_reason = 0
        self.active = False
        self.run = 0
        self.hold_exit = cfg.HOLD_EXIT_REST_WINDOWS
        self.conf = cfg.CONF_MIN_Q14 if conf is None else conf
        if not 1 <= self.conf <= 16384:
            raise ValueError("hold-exit confidence %r outside 1..16384 (Q14)" % (self.conf,))
        self.action = _STOP
        self.relief = array("i", bytes(4 * 4))
        self.wake = array("i", cfg.SAFE_POSTURE_DD)    # where a limp boot goes live
        self.prev = array("i", cfg.SAFE_POSTURE_DD)    # commanded angles before this window's step
        self.ahead = None       # (prev, pos) before the pulses: `PostureKeeper.ahead` (App)

    # --- the writes (the only ones) ---
    def refresh(self):
        """Write every servo's pulse (`servos.pulse`)."""
        hal = self.hal
        p = self.servos.pulse
        for i in range(self.n):
            hal.servo_pulse_us(i, p[i])

    def drive(self):
        """Write every motor's duty (`tactile.duty`)."""
        hal = self.hal
        d = self.tactile.duty
        for r in range(self.regions):
            hal.motor_duty(r, d[r])

    # --- entries: none of them moves the hand toward a goal ---
    def start(self, posture, wake=None):
        """An entry at `posture` (deci-degrees, inside every servo's travel,
        else ValueError): commanded at once, the relief armed. None: limp
        (pulses 0) until the user's first movement, then live at `wake` (a
        stale record's posture, inside the travel) or SAFE_POSTURE_DD.
        Motors off."""
        s = self.servos
        if posture is None:
            self.run = -1
            w = self.wake
            for i in range(self.n):
                w[i] = self.cfg.SAFE_POSTURE_DD[i] if wake is None else wake[i]
            s.release()
            self.refresh()
        else:
            s.start(posture)
            self.refresh()
            self.begin()
        self.off()

    def still(self):
        """Stop where it is: targets = commanded angles, pulses rewritten
        there (if live)."""
        s = self.servos
        self.hand.stop()
        if s.started:
            s.hold()
            s.refresh()
            self.refresh()

    def begin(self):
        """An entry: arm the grip relief (if live); the classifier moves
        nothing until the user's rest (`run` -1)."""
        self.run = -1
        g = self.relief
        k = self.cfg.GRIP_RELIEF_MAX_DD
        g[0] = k
        g[1] = k
        g[2] = 1 if k > 0 and self.servos.started else 0
        g[3] = 0

    def take_posture(self, pos):
        """Adopt `pos` (deci-degrees) as the commanded posture without
        writing: another Motion drove these outputs there (a HIL run with
        HIL_DRIVES_SERVOS); the relief is armed."""
        s = self.servos
        for i in range(s.n):
            s.pos[i] = pos[i]
            s.target[i] = pos[i]
        s.started = True
        self.begin()

    def off(self):
        """Every motor off."""
        self.tactile.off()
        self.drive()

    def release(self):
        """Pulses off (servos limp), motors off: shutdown only."""
        self.servos.release()
        self.refresh()
        self.off()

    # --- hold ---
    def fault(self, code, active=False):
        """Enter (or stay in) the hold: motion stops, pulses rewritten at the
        commanded angles, motors off unless `active` (they keep following
        the FSRs: an object may be gripped)."""
        self.hold = True
        self.hold_reason = code
        self.active = active
        self.run = 0
        self.action = _STOP
        try:
            self.still()
        finally:
            if not active:
                self.off()

    def reset(self):
        """Out of hold: only `App.reset` (code on the board) calls it."""
        self.hold = False
        self.hold_reason = 0
        self.active = False
        self.run = 0

    # --- the per-window path of the App's own classifier ---
    def window(self, action, raw, conf, ok, speed_q8):
        """One window: `action` (ACTION_*) of the smoothed decision, `raw` /
        `conf` the classifier's raw class and Q14 confidence, `ok` no bad
        signal, `speed_q8` the proportional speed fraction (Q8, `control.Speed`;
        `Hand.update` caps every step at the slew step). Call after
        `tactile.sense()`. Returns True if this window left the hold or,
        after an entry, was the user's first rest (the App forgets its
        smoothed decision then)."""
        s = self.servos
        t = self.tactile
        if self.hold:
            if ok and raw == self.rest and conf >= self.conf:
                if self.run < _SAT:
                    self.run += 1
            else:
                self.run = 0
            self.action = _STOP
            self.hand.stop()
            if s.started:
                s.update()
                self.refresh()
            if self.active:
                t.drive()
            else:
                t.off()
            self.drive()
            if self.run >= self.hold_exit:
                self.reset()
                return True
            return False
        f = t.forces
        w = False
        if self.run < 0:
            action = _STOP                  # an entry: nothing moves before the user's rest
            if ok and raw == self.rest and conf >= self.conf:
                self.run = 0
                w = True
        if not s.started:
            ok = action == _OPEN
            if action != _STOP and not ok:
                ok = True
                for r in range(self.regions):
                    if f[r] >= t.f_on:
                        ok = False          # something is held: stay limp
            if ok:
                s.start(self.wake)              # then this window's step
                self.begin()
                self.run = 0
            else:
                action = _STOP
        self.action = action
        hal = self.hal
        if s.started:
            self.hand.update(action, f, speed_q8)
            g = self.relief
            if g[2]:
                if action != _STOP:
                    g[2] = 0                # the user moves: `Hand` limits closing
                else:
                    self.limit(f)
            pos = s.pos
            prev = self.prev
            for i in range(self.n):
                prev[i] = pos[i]
            s.update()
            if self.ahead is not None:
                self.ahead(prev, pos)       # the write-ahead record, before the pulses
            p = s.pulse                     # `refresh()` and `drive()` inline: the window's path
            i = 0
            try:
                while i < self.n:
                    hal.servo_pulse_us(i, p[i])
                    i += 1
            except Exception:
                while i < self.n:           # not delivered: the step is not taken (no late step on hold)
                    pos[i] = prev[i]
                    i += 1
                s.refresh()
                raise
        t.drive()
        d = t.duty
        for r in range(self.regions):
            hal.motor_duty(r, d[r])
        return w

    limit = _limit      # the grip relief (device.hand.grip_relief)
