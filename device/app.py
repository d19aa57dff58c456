"""The device application loop; the same file runs on a board and in hal_sim.

    app = App(hal)          # model None -> device.weights, cfg None -> device.hand_config
    app.start()             # safe start posture, motors off, EMG sampling on
    app.run()               # or: while True: app.step()

Fixed schedule, one pass per EMG window (every `hop` samples, 32 ms at
2 kHz / 64): classify -> smooth -> read FSRs -> control (force limit) ->
servo update and refresh -> tactile feedback. While no window is ready the
loop calls `hal.poll()`.

Hold state (`app.hold`): motion stops, servos keep their last position
refreshed, coin motors off. Entered on any exception in the per-window path,
on a bad electrode signal (a channel saturated at an ADC rail or flat, see
hand_config CLIP_MAX_PCT / FLAT_MAD_Q4; `app.bad_channel` names it) and on
`app.fault(code)`; left only after HOLD_EXIT_REST_WINDOWS confident rest
windows in a row with a clean signal, or by a reset.

Public state after a processed window: `decision` (smoothed class index),
`raw_class`, `confidence` (Q14), `angles` (commanded servo angles,
deci-degrees: 0..1800 = 0..180 degrees, array('i')), `pulses` (us),
`duty` (motor duty 0..65535, array('i')), `forces` (per region, mN),
`hold` (bool), `windows` (count), `faults`, `last_error`, `busy_us`
(processing time of the last window).
"""

from device import hand_config
from device.control import Smoother, Hand, actions_for
from device.gate import Gate, control_of
from device.servo import Servos
from device.tactile import Tactile

try:
    from time import ticks_diff as _ticks_diff
except ImportError:                      # CPython
    def _ticks_diff(a, b):
        return a - b

# fault codes for `fault()` / `hold_reason`
FAULT_NONE = 0
FAULT_EXCEPTION = 1
FAULT_PIPELINE = 2
FAULT_SIGNAL = 4        # (3 is link_main's FAULT_LINK)


class App:
    """acquire -> window -> features -> classify -> smooth -> servos -> tactile."""

    def __init__(self, hal, model=None, cfg=None, classifier=None):
        if cfg is None:
            cfg = hand_config
        hand_config.check(cfg)
        if classifier is None:
            if model is None:
                from device import model as _model
                import device.weights
                model = _model.load_model(device.weights)
            from device.pipeline import Classifier
            classifier = Classifier(model)
        else:
            model = classifier.model
        for name, want in (("channels", model.channels), ("fs", model.fs),
                           ("adc_min", model.adc_min), ("adc_max", model.adc_max)):
            got = getattr(hal, name)
            if got != want:
                raise ValueError("HAL %s is %r but the weights (%s) need %r"
                                 % (name, got, getattr(model, "source", "?"), want))
        self.hal = hal
        self.cfg = cfg
        self.model = model
        self.clf = classifier
        self.hop_us = model.hop * 1000000 // model.fs
        self.actions, rest = actions_for(model.class_names, cfg)
        self.rest = rest
        # the user's calibration from the weights module, hand_config where it has none
        vote_n, onset_k, conf_q14, rest_q4, onset_only = control_of(model, cfg)
        self.gate = Gate(len(model.class_names), rest, conf_q14, rest_q4, onset_only)
        self.smoother = Smoother(len(model.class_names), rest, vote_n, onset_k, 0)
        self.servos = Servos(hal, cfg, self.hop_us)
        self.hand = Hand(cfg, self.servos, self.hop_us)
        self.tactile = Tactile(hal, cfg, self.hop_us)
        self.angles = self.servos.pos
        self.pulses = self.servos.pulse
        self.duty = self.tactile.duty
        self.forces = self.tactile.forces
        self.hold_exit = cfg.HOLD_EXIT_REST_WINDOWS
        # samples per window at a rail that mark a channel saturated
        self.clip_max = (model.window * cfg.CLIP_MAX_PCT + 99) // 100
        self.flat_q4 = cfg.FLAT_MAD_Q4
        self.bad_channel = -1       # channel of the last signal fault, -1 none
        self.decision = rest
        self.raw_class = rest
        self.confidence = 0
        self.action = hand_config.ACTION_STOP
        self.hold = False
        self.hold_reason = FAULT_NONE
        self.windows = 0
        self.faults = 0
        self.last_error = None
        self.busy_us = 0
        self._rest_run = 0
        self.started = False

    # --- life cycle ---
    def start(self):
        """Safe start posture (never a blind 'open'), motors off, sampling on."""
        self.servos.start(self.cfg.SAFE_POSTURE_DD)
        self.tactile.off()
        self.smoother.reset()
        self.hand.stop()
        self.clf.reset()
        self.hal.start_emg(self.clf.ring)
        self.started = True
        self.hal.status(2 if self.hold else 1)

    def stop(self):
        """Stop sampling and motors; servos keep their position refreshed by the
        PWM hardware (call `servos.release()` yourself to let them go limp)."""
        self.hal.stop_emg()
        self.tactile.off()
        self.hand.stop()
        self.started = False
        self.hal.status(0)

    def reset(self):
        """Leave hold and start over (same as a power-on: safe posture)."""
        self.hold = False
        self.hold_reason = FAULT_NONE
        self._rest_run = 0
        self.start()

    # --- hold ---
    def fault(self, code=FAULT_PIPELINE):
        """Enter the hold state: motion stops, servos refreshed, motors off."""
        self.hold = True
        self.hold_reason = code
        self._rest_run = 0
        self.faults += 1
        self.action = hand_config.ACTION_STOP
        try:
            self.hand.stop()
            self.servos.refresh()
        except Exception:
            pass
        try:
            self.tactile.off()
        except Exception:
            pass
        try:
            self.hal.status(2)
        except Exception:
            pass

    # --- loop ---
    def step(self):
        """One loop iteration: True if a window was processed (or failed into
        hold), False after `hal.poll()` if none was ready."""
        try:
            c = self.clf.step()
        except Exception as e:
            self.last_error = e
            self.fault(FAULT_EXCEPTION)
            self.windows += 1
            self.hal.poll()
            return True
        if c < 0:
            self.hal.poll()
            return False
        try:
            self._window(c)
        except Exception as e:
            self.last_error = e
            self.fault(FAULT_EXCEPTION)
        self.windows += 1
        return True

    def _bad_signal(self):
        """Index of a saturated or flat channel in this window, or -1."""
        clf = self.clf
        clipped = clf.clipped
        act = clf.activity
        for ch in range(len(act)):
            if clipped[ch] >= self.clip_max or act[ch] < self.flat_q4:
                return ch
        return -1

    def _window(self, c):
        t0 = self.hal.ticks_us()
        clf = self.clf
        self.raw_class = c
        self.confidence = clf.confidence
        sm = self.smoother
        d = sm.step(self.gate.step(c, clf.confidence, clf.activity, sm.out), clf.confidence)
        self.decision = d
        tac = self.tactile
        tac.sense()
        bad = self._bad_signal()
        if bad >= 0:
            self.bad_channel = bad
            if not self.hold:
                self.fault(FAULT_SIGNAL)
        if self.hold:
            if bad < 0 and sm.gated == self.rest:
                self._rest_run += 1
            else:
                self._rest_run = 0
            self.action = hand_config.ACTION_STOP
            self.hand.stop()
            self.servos.update()
            tac.off()
            if self._rest_run >= self.hold_exit:
                self.hold = False
                self.hold_reason = FAULT_NONE
                self._rest_run = 0
                sm.reset()
                self.decision = sm.out
                self.hal.status(1)
        else:
            a = self.actions[d]
            self.action = a
            self.hand.update(a, tac.forces, clf.activity)
            self.servos.update()
            tac.drive()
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
