"""The motion authority: the one owner of the commanded posture, and the only
code that writes servo pulses (`hal.servo_pulse_us`) and coin-motor duty
(`hal.motor_duty`) (tests/test_motion.py scans device/ and boards/ for any
other caller). Every path asks it: `device.app.App` (start, reset, resume,
idle, streaming, the classifier), `device.hil`, `device.stream_mode`,
`device.board_main`'s boot failure. Its drivers compute and write nothing
themselves (`device.servo.Servos`: slew and pulses, `device.control.Hand`:
gesture -> targets with the closing force limit, `device.tactile.Tactile`:
FSR forces and motor duty).

What it enforces, in one place:
- Slew: a commanded angle moves by at most the servo's slew step per window
  (`Servos.update`); only `start` (a posture commanded at an entry, or going
  live) sets an angle directly.
- Authority: `window(action, ...)` is the only call that moves the hand
  toward a gesture's goal, and only `App` calls it, once per window of its
  own classifier (tests/test_motion.py checks the callers). Every other entry
  (`keep`, `hold_still`, `start`, `release`) stops motion where it is. A HIL
  App's Motion writes to its `device.hal_stream.StreamHAL`, which reaches the
  board's outputs only with hand_config HIL_DRIVES_SERVOS = 1.
- Hold: `hold`, `hold_reason`; entered by `hold_still(code, feedback)` (any
  fault), left only by the rule in `window`: HOLD_EXIT_REST_WINDOWS windows
  in a row whose raw class is rest at a confidence of at least `exit_conf`
  (hand_config HOLD_EXIT_CONF_Q14, raised by the weights' calibrated rest
  threshold) with a clean signal. While on hold nothing moves (the grip
  relief below waits for the hold to end).
- Grip force at every entry: `start`, `keep(entry=True)` and `adopt` arm a
  relief: in one of the first GRIP_RELIEF_WINDOWS windows out of hold, a
  region above GRIP_FORCE_LIMIT_MN + GRIP_RELIEF_ABOVE_MN starts it (else it
  disarms); then each window a region above GRIP_FORCE_LIMIT_MN makes its servo
  (REGION_SERVO) back off toward OPEN_DD at the slow closing step
  (CLOSE_SPEED_DDPS x GRIP_SLOW_PCT, below the slew step), by at most
  GRIP_RELIEF_MAX_DD per servo, until every region is within the limit;
  then it disarms. While closing, `Hand` stops at the limit.
- No record, no opening: after `start(None)` (a boot without a valid
  posture record) no pulse is written (0: the servos are limp and stay
  where they are) and nothing is recorded, until the user's first
  movement: an OPEN decision, or any other movement while no region reads
  contact (FORCE_CONTACT_MN: nothing held, so an opening drops nothing).
  Then every servo goes live at once at SAFE_POSTURE_DD (relaxed,
  half-flexed: with nothing held it drops nothing; on an OPEN the user asks
  for the opening), that window's step follows, and `went_live` is set for
  it (the App then starts the posture record there).

Per window allocation-free, integers only, every value within +/-2**30.
"""

from array import array

from device import hand_config as _hc
from device.control import Hand
from device.servo import Servos
from device.tactile import Tactile

_STOP = _hc.ACTION_STOP
_OPEN = _hc.ACTION_OPEN
_SAT = 0x3FFFFFFF


def motors_off(hal, regions):
    """Every coin motor off (duty 0), each write tried on its own (a board that
    failed to start: `device.board_main.boot_failure`)."""
    for r in range(regions):
        try:
            hal.motor_duty(r, 0)
        except Exception:
            pass


class Motion:
    """See the module docstring. Attributes: `servos`, `hand`, `tactile` (the
    drivers), `hold`, `hold_reason`, `feedback` (motors follow the FSRs in
    this hold), `rest_run`, `exit_conf` (Q14), `action` (last applied),
    `relieving`, `relief_left` (deci-degrees, per servo), `went_live`."""

    def __init__(self, hal, cfg, hop_us, rest, exit_conf_q14=None):
        self.hal = hal
        self.servos = s = Servos(hal, cfg, hop_us)
        self.hand = h = Hand(cfg, s, hop_us)
        self.tactile = t = Tactile(hal, cfg, hop_us)
        self.n = s.n
        self.regions = t.n
        self.rest = rest
        self.hold = False
        self.hold_reason = 0
        self.feedback = False
        self.rest_run = 0
        self.hold_exit = cfg.HOLD_EXIT_REST_WINDOWS
        self.exit_conf = cfg.HOLD_EXIT_CONF_Q14 if exit_conf_q14 is None else exit_conf_q14
        if not 1 <= self.exit_conf <= 16384:
            raise ValueError("hold-exit confidence %r outside 1..16384 (Q14)" % (self.exit_conf,))
        self.action = _STOP
        self.went_live = False
        # where the servos go live after a boot without a record (see the module docstring)
        self.live_dd = array("i", cfg.SAFE_POSTURE_DD)
        self.contact_mn = cfg.FORCE_CONTACT_MN
        self.limit_mn = cfg.GRIP_FORCE_LIMIT_MN
        self.region_servo = bytearray(cfg.REGION_SERVO)
        # toward open, per hand servo: +1 if OPEN_DD lies above CLOSED_DD
        self.open_sign = array("i", [1 if cfg.OPEN_DD[i] > cfg.CLOSED_DD[i] else -1 for i in range(2)])
        self.relief_step = max(1, h.close_step * h.slow_q8 >> 8)
        self.relief_max = cfg.GRIP_RELIEF_MAX_DD
        self.relief_above = cfg.GRIP_FORCE_LIMIT_MN + cfg.GRIP_RELIEF_ABOVE_MN
        self.relief_windows = cfg.GRIP_RELIEF_WINDOWS
        self._relief_wait = 0       # windows left for a region to pass relief_above
        self.relief_left = array("i", bytes(4 * 2))
        self.relieving = False
        self._relief_on = False

    # --- writes (the only ones) ---
    def _write_pulses(self):
        hal = self.hal
        pulse = self.servos.pulse
        for i in range(self.n):
            hal.servo_pulse_us(i, pulse[i])

    def _write_duty(self):
        hal = self.hal
        duty = self.tactile.duty
        for r in range(self.regions):
            hal.motor_duty(r, duty[r])

    # --- entries: none of them moves the hand toward a goal ---
    def start(self, posture):
        """An entry at `posture` (deci-degrees, inside every servo's travel,
        else ValueError): commanded at once, the grip relief armed. None:
        limp (pulses 0) until the user's first movement. Motors off."""
        s = self.servos
        if posture is None:
            s.release()
            self._write_pulses()
        else:
            s.start(posture)
            self._write_pulses()
            self._arm()
        self.motors_off()

    def keep(self, entry=False):
        """Stop where it is: targets = commanded angles, pulses rewritten
        there (if live). `entry`: the grip relief is armed (resume, reset)."""
        s = self.servos
        self.hand.stop()
        if s.started:
            s.hold()
            s.refresh()
            self._write_pulses()
            if entry:
                self._arm()

    def adopt(self, pos):
        """Adopt `pos` (deci-degrees) as the commanded posture without
        writing: another Motion drove these outputs there (a HIL run with
        HIL_DRIVES_SERVOS); the relief is armed."""
        s = self.servos
        for i in range(s.n):
            s.pos[i] = pos[i]
            s.target[i] = pos[i]
        s.started = True
        self._arm()

    def motors_off(self):
        self.tactile.off()
        self._write_duty()

    def release(self):
        """Pulses off (servos limp), motors off: shutdown only."""
        self.servos.release()
        self._write_pulses()
        self.motors_off()

    # --- hold ---
    def hold_still(self, code, feedback=False):
        """Enter (or stay in) the hold: motion stops, pulses rewritten at the
        commanded angles, motors off unless `feedback` (the FSRs still drive
        them: an object may be gripped)."""
        self.hold = True
        self.hold_reason = code
        self.feedback = feedback
        self.rest_run = 0
        self.action = _STOP
        try:
            self.keep()
        finally:
            if not feedback:
                self.motors_off()

    def clear_hold(self):
        """Only `App.reset` (code on the board, a power-on without the cut)."""
        self.hold = False
        self.hold_reason = 0
        self.feedback = False
        self.rest_run = 0

    # --- the per-window path of the App's own classifier ---
    def window(self, action, raw, conf_q14, clean, activity):
        """One window: `action` (ACTION_*) of the smoothed decision, `raw` /
        `conf_q14` the classifier's raw class and confidence, `clean` no bad
        signal, `activity` per channel (Q4 counts). Call after
        `tactile.sense()`. Returns True if this window left the hold."""
        s = self.servos
        tac = self.tactile
        self.went_live = False
        if self.hold:
            if clean and raw == self.rest and conf_q14 >= self.exit_conf:
                if self.rest_run < _SAT:
                    self.rest_run += 1
            else:
                self.rest_run = 0
            self.action = _STOP
            self.hand.stop()
            if s.started:
                s.update()
                self._write_pulses()
            if self.feedback:
                tac.drive()
            else:
                tac.off()
            self._write_duty()
            if self.rest_run >= self.hold_exit:
                self.clear_hold()
                return True
            return False
        if not s.started:
            if action == _OPEN or (action != _STOP and self._untouched()):
                s.start(self.live_dd)       # then this window's step, as from a record
                self._arm()
                self.went_live = True
            else:
                action = _STOP
        self.action = action
        if s.started:
            self.hand.update(action, tac.forces, activity)
            if self.relieving:
                self._relieve()
            s.update()
            self._write_pulses()
        tac.drive()
        self._write_duty()
        return False

    def _untouched(self):
        f = self.tactile.forces
        for r in range(self.regions):
            if f[r] >= self.contact_mn:
                return False
        return True

    def _arm(self):
        m = self.relief_max
        self.relief_left[0] = m
        self.relief_left[1] = m
        self.relieving = m > 0
        self._relief_on = False     # a region passed relief_above since the entry
        self._relief_wait = self.relief_windows

    def _relieve(self):
        # a region above the limit: its servo's target backs off toward open
        f = self.tactile.forces
        rs = self.region_servo
        lim = self.limit_mn
        if not self._relief_on:
            for r in range(self.regions):
                if f[r] > self.relief_above:
                    self._relief_on = True
            if not self._relief_on:
                w = self._relief_wait - 1
                self._relief_wait = w
                if w <= 0:
                    self.relieving = False  # the entry's grip is within the limit's margin
                return
        over0 = False
        over1 = False
        for r in range(self.regions):
            if f[r] > lim:
                if rs[r] == 0:
                    over0 = True
                else:
                    over1 = True
        if not (over0 or over1):
            self.relieving = False      # within the limit: the entry is done
            return
        s = self.servos
        left = self.relief_left
        busy = False
        for i in range(2):
            if (over0 if i == 0 else over1) and left[i] > 0:
                st = self.relief_step if self.relief_step < left[i] else left[i]
                left[i] -= st
                sg = self.open_sign[i]
                p = s.pos[i]
                if (s.target[i] - p) * sg < st:         # unless the user opens faster
                    s.set_target(i, p + sg * st)
                if left[i] > 0:
                    busy = True
        if not busy:
            self.relieving = False      # budget spent (an FSR that does not follow)
