"""Per-user decision gate between the classifier and the smoother.

`Gate.step(cls, conf_q14, activity) -> class index`, per window, allocation-free:
1. rest gate: if the window's activity (per-channel mean absolute deviation,
   Q4 counts, as every feature kernel writes it) is below the user's rest
   threshold `rest_q4[c]` on every channel, the window is rest whatever the
   classifier says (no threshold tuple: no rest gate);
2. confidence gate: a window whose Q14 confidence is below its class's
   threshold `conf_q14[cls]` counts as rest; with `onset_only` only when its
   class is not the decision already running (`current`), so the threshold
   guards starting or switching a movement and a running one keeps its own
   low-confidence windows (a weights module's CONF_MIN_Q14 works this way;
   hand_config's single CONF_MIN_Q14 gates every window);
3. confidence floor: a window whose confidence is below its class's floor
   `floor_q14[cls]` (the weights module's PLAUS_CONF_FLOOR_Q14, fitted by
   `trainer.plausible` on the training data; none: no floor) counts as rest
   on every window, the running decision's included: no class moves the
   hand on a guess.
Only comparisons of small ints; nothing leaves the +/-2**30 range.

`control_of(model, cfg)` gives the settings the device runs: the per-user
calibration a weights module carries (`trainer.calibrate`, checked by
`device.model.check_control`), and `cfg` (hand_config) for whatever a module
leaves at its default (0 / empty): (vote_n, onset_k, conf_q14 tuple per class,
rest_q4 tuple per channel or None, onset_only).
"""

from array import array


def control_of(model, cfg):
    """(vote_n, onset_k, conf_q14 per class, rest_q4 per channel or None, onset_only)."""
    n = getattr(model, "vote_n", 0) or cfg.VOTE_N
    k = getattr(model, "onset_k", 0) or cfg.ONSET_K
    if k > n:
        k = n
    conf = getattr(model, "conf_min_q14", ())
    onset_only = len(conf) > 0
    if not onset_only:
        conf = (cfg.CONF_MIN_Q14,) * len(model.class_names)
    gate = getattr(model, "rest_gate_q4", ()) or None
    return n, k, tuple(conf), gate, onset_only


class Gate:
    """Rest gate and per-class confidence thresholds (see the module docstring)."""

    def __init__(self, n_classes, rest, conf_q14, rest_q4=None, onset_only=False, floor_q14=None):
        if len(conf_q14) != n_classes:
            raise ValueError("%d confidence thresholds for %d classes" % (len(conf_q14), n_classes))
        for v in conf_q14:
            if not 0 <= v <= 16384:
                raise ValueError("confidence threshold %r outside 0..16384 (Q14)" % (v,))
        if not 0 <= rest < n_classes:
            raise ValueError("rest class %r outside 0..%d" % (rest, n_classes - 1))
        self.rest = rest
        self.conf = array("i", conf_q14)
        self.channels = 0 if rest_q4 is None else len(rest_q4)
        self.level = array("i", rest_q4 if rest_q4 is not None else (0,))
        for v in self.level:
            if not 0 <= v < 1 << 30:
                raise ValueError("rest gate threshold %r outside 0..2**30-1 (Q4 counts)" % (v,))
        self.onset_only = bool(onset_only)
        if floor_q14 is not None and len(floor_q14) == 0:
            floor_q14 = None
        if floor_q14 is not None and len(floor_q14) != n_classes:
            raise ValueError("%d confidence floors for %d classes" % (len(floor_q14), n_classes))
        self.floor = array("i", floor_q14 if floor_q14 is not None else bytes(4 * n_classes))
        for v in self.floor:
            if not 0 <= v <= 16384:
                raise ValueError("confidence floor %r outside 0..16384 (Q14)" % (v,))
        self.active = True          # last window passed the rest gate

    def step(self, cls, conf_q14, activity, current=-1):
        """This window's class after the gates (`activity`: Q4 counts per channel,
        `current`: the decision running before this window, -1 none)."""
        n = self.channels
        if n:
            lv = self.level
            on = False
            for c in range(n):
                if activity[c] >= lv[c]:
                    on = True
                    break
            self.active = on
            if not on:
                return self.rest
        if conf_q14 < self.floor[cls]:
            return self.rest
        if conf_q14 < self.conf[cls] and not (self.onset_only and cls == current):
            return self.rest
        return cls
