"""`App.__init__`'s body (`device.app`): boot-only, so a board compiling
device/ from .py forgets it once its App is built (`device.board_main`)."""

from device import hand_config
from device.config import FAULT_NONE
from device.hand.control import Smoother, Speed, actions_for
from device.hand.gate import Gate, control_of
from device.hand.motion import Motion
from device.safety.posture import PostureKeeper
from device.safety.quality import Quality, REASON_OK
from device.safety.watchdog import Guard


def init(self, hal, model, cfg, classifier, posture, guard):
    """Set up App `self` (arguments: `App`)."""
    if cfg is None:
        cfg = hand_config
    hand_config.check(cfg)
    if classifier is None:
        if model is None:
            from device import model as _model
            import device.trained.weights
            model = _model.load_model(device.trained.weights)
        from device.dsp.pipeline import Classifier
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
    self.gate = Gate(len(model.class_names), rest, conf_q14, rest_q4, onset_only,
                     getattr(model, "conf_floor_q14", None))
    self.smoother = Smoother(len(model.class_names), rest, vote_n, onset_k, 0,
                             getattr(model, "onset_q14", 0))
    # proportional speed from the module's speed block (constant without one)
    self.speed = Speed(len(model.class_names), rest, getattr(model, "speed", None), cfg)
    # the hold-exit floor: hand_config's, raised by a calibrated rest threshold
    c = cfg.CONF_MIN_Q14 if cfg.CONF_MIN_Q14 > 0 else 1
    if onset_only and conf_q14[rest] > c:
        c = conf_q14[rest]
    self.motion = m = Motion(hal, cfg, self.hop_us, rest, c)
    self.servos = m.servos
    self.hand = m.hand
    self.tactile = m.tactile
    self.angles = self.servos.pos
    self.pulses = self.servos.pulse
    self.duty = self.tactile.duty
    self.forces = self.tactile.forces
    # per-channel signal quality against the user's limits (device.safety.quality)
    self.quality = Quality(model, cfg)
    # windows unlike the user's training data (device.safety.plausible), judged as a signal fault;
    # imported only for weights that carry its limits (a board compiling device/ from .py
    # spends no RAM on it otherwise)
    if getattr(model, "plausible", None) is not None:
        from device.safety.plausible import Plausible
    else:
        from device.safety.plausible_off import Plausible
    self.plausible = Plausible(model)
    self.bad_channel = -1       # channel of the last signal fault, -1 none
    self.bad_reason = REASON_OK  # its device.safety.quality REASON_* code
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
    self.started = False
    self.lost_windows = 0
    self._loss = 0
    self._fsr_open = -1
    self.loss_weight = cfg.LOSS_WEIGHT
    self.loss_hold = cfg.LOSS_HOLD_SCORE
    if posture is None:
        posture = PostureKeeper(self.servos.n, cfg, self.hop_us,
                                getattr(hal, "posture_store", None),
                                getattr(hal, "posture_fast", None))
    self.posture = posture
    m.ahead = posture.ahead     # the store's write-ahead before a window's pulses
    if guard is None:
        guard = Guard(hal, cfg.DEADLINE_HOPS * model.hop,
                      getattr(hal, "wdt", None), self.tactile.n)
    self.guard = guard
    self._blink = False         # the LED shows a store-fault blink phase (step())
    # a HAL that counts samples it could not take (`missed`: every board HAL)
    self._has_missed = hasattr(hal, "missed")
    self._missed = hal.missed if self._has_missed else 0
    self._hop = model.hop
