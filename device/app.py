"""The device application loop; the same file runs on a board and in hal_sim.

    app = App(hal)          # model None -> device.trained.weights, cfg None -> device.hand_config
    app.start()             # saved posture (or limp: no record), motors off, sampling on
    app.run()               # or: while True: app.step()

Fixed schedule, one pass per EMG window (every `hop` samples, 32 ms at
2 kHz / 64): classify -> smooth -> read FSRs -> `device.hand.motion.Motion.window`
(control with the force limit, servo update and refresh, tactile feedback).
While no window is ready the loop calls `hal.poll()`. `self.motion` is the
motion authority: the only writer of servo pulses and motor duty, the owner of
the commanded posture and of the hold state; every path below asks it.

Hold state (`app.hold`): motion stops, servos keep their last position
refreshed, coin motors off. Entered on any exception in the per-window path,
on a bad electrode signal (`device.safety.quality`: saturated, contact lost, dropout,
mains, baseline step, motion artefact or drift, against the user's limits;
`app.bad_channel` and `app.bad_reason` name it; tactile feedback keeps
running in a signal hold, the FSRs do not depend on the EMG, and any other
fault during a signal hold takes over its reason and turns the motors off) and on
`app.fault(code)`, on a software-deadline trip (`device.safety.watchdog`: no window
for DEADLINE_HOPS hops) and on sustained window loss (LOSS_WEIGHT per lost
window, -1 per processed one, hold at LOSS_HOLD_SCORE); left only after
HOLD_EXIT_REST_WINDOWS windows in a row whose raw class is rest at a
confidence of at least CONF_MIN_Q14 (or the weights' calibrated rest
threshold, if higher) with a clean signal (the user's muscles), never by a
link command and never by windows the confidence gate turned into rest. Opt-in: an FSR that reads
as disconnected (hand_config FSR_OPEN_MAX_COUNTS) holds and blocks closing.
The watchdog (`guard.fed()`) is fed only after a window that completed
without an exception (classifier, control, drivers); see `step()`.

No jumps: every commanded angle moves by at most the servo slew step per
window. `start()` commands the posture saved by `device.safety.posture` (the last
commanded one, so a reset keeps the grip); `resume()` (after streaming, HIL
or idle) and `reset()` keep the commanded posture. `start(posture=...,
hold_reason=...)` starts from a given posture (a HIL run starts from the
board's) and, optionally, in hold. Every entry arms the grip relief: a region
pressed well above GRIP_FORCE_LIMIT_MN backs its servo off toward open (slow
step, at most GRIP_RELIEF_MAX_DD) until within the limit (`device.hand.motion`).

Boot with no valid posture record (`posture.restore()` None, a record
outside a servo's travel, or a stale one: `posture.trusted()` False, it may be
behind the servos): no opening is commanded. The servos get no pulses
(PWM off: limp, they stay where they are), nothing is recorded, and the hand
waits for the user's first movement after a rest (`device.hand.motion`): an
OPEN, or any other movement while no FSR reads contact (nothing is held).
Then every servo goes live at once, at the stale record's posture if there
was one (it trails the servos by at most POSTURE_MOVING_SAVE_DD + one slew
step), else at SAFE_POSTURE_DD, and the record starts there. A close
while something touches an FSR keeps the hand limp (its position is unknown:
closing from a guess could open it first). `servos.started` says whether the
servos are commanded.

Public state after a processed window: `decision` (smoothed class index),
`raw_class`, `confidence` (Q14), `angles` (commanded servo angles,
deci-degrees: 0..1800 = 0..180 degrees, array('i')), `pulses` (us),
`duty` (motor duty 0..65535, array('i')), `forces` (per region, mN),
`hold` (bool), `hold_reason` (copies of `motion`'s), `windows` (count), `faults`, `last_error`, `busy_us`
(processing time of the last window), `lost_windows` (windows lost to
overruns, saturating below 2**30), `guard` (`device.safety.watchdog.Guard`),
`posture` (`device.safety.posture.PostureKeeper`).
"""

from device import hand_config
# the App's parts, built by `device.app_init`: imported with this module (on a
# board compiling .py, before `board_main.build` frees its boot room)
from device.hand.control import Smoother, Speed, actions_for  # noqa: F401
from device.hand.gate import Gate, control_of  # noqa: F401
from device.hand.motion import Motion  # noqa: F401
from device.safety.quality import Quality, REASON_OK  # noqa: F401
from device.ticks import ticks_diff as _ticks_diff
from device.app_start import reset as _reset, resume as _resume, start as _start
from device.safety.posture import PostureKeeper  # noqa: F401
from device.safety.watchdog import Guard  # noqa: F401

# fault codes for `fault()` / `hold_reason` (device.config)
from device.config import (FAULT_EXCEPTION, FAULT_FSR, FAULT_NONE, FAULT_OVERRUN,  # noqa: F401
                           FAULT_PIPELINE, FAULT_SIGNAL, FAULT_STALL)
_SAT = 0x3FFFFFFF       # counters saturate here (small ints on a 32-bit port)
# hal.status codes of the store-fault blink (device.hal; 1 running, 2 hold)
STATUS_STORE_ON = 4     # LED on (the blink of a holding hand)
STATUS_STORE_OFF = 5    # LED off (the blink of a running hand)


class App:
    """acquire -> window -> features -> classify -> smooth -> servos -> tactile."""

    def __init__(self, hal, model=None, cfg=None, classifier=None, posture=None, guard=None):
        from device.app_init import init
        init(self, hal, model, cfg, classifier, posture, guard)

    # --- life cycle (start, resume, reset: device.app_start) ---
    start = _start
    resume = _resume
    reset = _reset

    def _begin_sampling(self):
        """Motion stopped, motors off, smoothing, ring, quality baseline and the
        stall deadline forgotten, EMG sampling on (the servos are not touched)."""
        self.motion.off()
        self.smoother.reset()
        self.speed.reset()
        self.hand.stop()
        self.clf.reset()
        self.quality.reset()
        self.guard.since = 0
        self.guard.tripped = False
        self._loss = 0
        self.hal.guard = self.guard
        self.hal.start_emg(self.clf.ring)
        self.started = True

    def take_posture(self, pos):
        """Adopt `pos` (deci-degrees) as the commanded posture without moving:
        another App (a HIL run allowed to drive the servos) drove them there;
        `resume()` follows."""
        self.motion.take_posture(pos)

    def still(self):
        """Stop motion where it is (servos refreshed at their commanded angle,
        motors off) without changing the hold state: streaming, idle, HIL."""
        self.motion.still()
        self.motion.off()

    def stop(self):
        """Stop sampling and motors; servos keep their position refreshed by the
        PWM hardware (call `motion.release()` yourself to let them go limp)."""
        self.hal.stop_emg()
        self.motion.off()
        self.hand.stop()
        self.started = False
        self.hal.status(0)

    # --- hold ---
    def fault(self, code=FAULT_PIPELINE):
        """Enter the hold state: motion stops, servos refreshed, motors off
        (kept on the FSRs in a signal hold: they do not depend on the EMG)."""
        if self.faults < _SAT:
            self.faults += 1
        self.action = hand_config.ACTION_STOP
        self.hold = True
        self.hold_reason = code
        try:
            self.motion.fault(code, code == FAULT_SIGNAL)
        except Exception:
            pass
        try:
            self.hal.status(2)
        except Exception:
            pass

    # --- loop ---
    def step(self):
        """One loop iteration: True if a window was processed (or failed into
        hold), False after `hal.poll()` if none was ready. Only a window that
        went through the whole path (classifier, control, drivers) without an
        exception feeds the watchdog (`guard.fed()`): a failed window holds
        the hand (FAULT_EXCEPTION) and counts as missed for the software
        deadline, which trips after DEADLINE_HOPS hops of them (motors off),
        and the hardware watchdog, no longer fed, resets the board after
        WDT_TIMEOUT_MS. While the posture store's last write failed
        (`posture.failing`; `posture.errors` counts them) the LED is inverted
        in windows 0-7 and 16-23 of every 64 (two 256 ms blinks every 2 s at
        a 32 ms hop: STATUS_STORE_ON / STATUS_STORE_OFF); nothing else
        changes, the hand is not touched."""
        try:
            c = self.clf.step()
        except Exception as e:
            self.last_error = e
            self.fault(FAULT_EXCEPTION)
            w = self.windows
            self.windows = 0 if w == _SAT else w + 1
            self.hal.poll()
            return True
        if c < 0:
            self.hal.poll()
            return False
        try:
            self._window(c)
        except Exception as e:
            self.last_error = e
            self.fault(FAULT_EXCEPTION)     # no feed: this window did not complete
            w = self.windows
            self.windows = 0 if w == _SAT else w + 1
            return True
        w = self.windows
        self.windows = 0 if w == _SAT else w + 1
        self.guard.fed()            # this window completed: the loop is healthy
        b = self.posture.failing and not w & 0x28
        if b != self._blink:
            self._blink = b
            h = self.hold
            self.hal.status((STATUS_STORE_ON if h else STATUS_STORE_OFF) if b else (2 if h else 1))
        return True

    def _losses(self):
        """Lost windows and deadline trips since the last window -> hold."""
        lost = self.clf.ring.take_lost()
        if self._has_missed:
            m = self.hal.missed
            if m != self._missed:
                d = m - self._missed
                self._missed = m
                if d > 0:
                    lost += (d + self._hop - 1) // self._hop
        if lost:
            n = self.lost_windows + lost
            self.lost_windows = n if n < _SAT else _SAT
            sc = self._loss + lost * self.loss_weight
            self._loss = sc if sc < _SAT else _SAT
            if sc >= self.loss_hold and self._may_fault():
                self.fault(FAULT_OVERRUN)
        elif self._loss:
            self._loss -= 1
        if self.guard.take_trip() and self._may_fault():
            self.fault(FAULT_STALL)

    def _may_fault(self):
        """A new non-signal fault is recorded unless the hand already holds
        for one: it replaces a signal hold (whose motors keep running)."""
        return not self.hold or self.hold_reason == FAULT_SIGNAL

    def _bad_signal(self):
        """Index of a channel with a bad signal in this window, or -1; its
        REASON_* in `_why` (device.safety.quality: rail, contact, dropout, mains, step
        or motion burst, drift; then device.safety.plausible: ceiling, stuck, spike,
        mains at a movement's level, shorted, a pattern that fits no training
        window of the class the gate passed)."""
        clf = self.clf
        q = self.quality
        bad = q.check(clf.ring.buf, clf.base, clf.clipped)
        self._why = q.reason
        if bad < 0:
            g = self.smoother.gated
            bad = self.plausible.check(clf, q.stats, -1 if g == self.rest else g)
            self._why = self.plausible.reason
        return bad

    def _window(self, c):
        t0 = self.hal.ticks_us()
        clf = self.clf
        self.raw_class = c
        self.confidence = clf.confidence
        sm = self.smoother
        d = sm.step(self.gate.step(c, clf.confidence, clf.activity, sm.out), clf.confidence)
        self.decision = d
        self._losses()
        tac = self.tactile
        tac.sense()
        o = tac.open_region
        if o >= 0 and self._fsr_open < 0:
            self.fault(FAULT_FSR)           # once per disconnection; closing stays blocked
        self._fsr_open = o
        bad = self._bad_signal()
        if bad >= 0:
            self.bad_channel = bad
            self.bad_reason = self._why
            if not self.hold:
                self.fault(FAULT_SIGNAL)
        m = self.motion
        a = self.actions[d]
        if a == hand_config.ACTION_CLOSE and tac.open_region >= 0:
            a = hand_config.ACTION_STOP     # no grip limit without the sensor: no closing
        s = self.servos
        o = s.started
        h = self.hold
        if m.window(a, c, clf.confidence, bad < 0, self.speed.step(d, clf.activity)):
            sm.reset()                      # the user's rest: left the hold, or armed after an entry
            self.decision = sm.out
            if h:
                self.hold = False
                self.hold_reason = FAULT_NONE
                self.hal.status(1)
        self.action = m.action
        if not o and s.started:
            self.posture.begin(s.pos)       # live at the user's first movement
        elif o:
            self.posture.update(s.pos)
        self.busy_us = _ticks_diff(self.hal.ticks_us(), t0)

    def run(self, max_windows=None):
        """Loop forever, or until `windows` has grown by `max_windows`."""
        if not self.started:
            self.start()
        if max_windows is None:
            while True:
                self.step()
        end = self.windows + max_windows
        while self.windows < end:
            self.step()
        return self.windows
