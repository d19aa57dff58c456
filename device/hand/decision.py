"""Decision smoothing (class indices per window) and the speed fraction.

`Smoother` (per window, class indices):
1. a window whose confidence is below CONF_MIN_Q14 counts as rest;
2. the last VOTE_N such decisions are kept; a movement that is running goes
   on while it holds a strict majority of them, and stops (rest) as soon as
   it loses it;
3. from rest, a movement starts when the last ONSET_K decisions agree on it
   or, with an evidence threshold `onset_q14` > 0 (the user's ONSET_Q14,
   `device.model_blocks.load_onset`), when its evidence reaches it: each window adds
   its confidence (Q14) to its decision's evidence and takes it off every
   other class's (never below 0; a rest decision only takes off), so a few
   confident windows start a movement sooner than many doubtful ones; the
   vote history is then filled with it (and the evidence cleared), so a
   single stray window does not stop it and a release takes ceil(VOTE_N / 2)
   rest windows.
Added delay (windows of `hop`): onset ONSET_K (or about onset_q14 / the
windows' confidence), release ceil(VOTE_N / 2).

`Speed` (per window): the mean over channels of the activity (per-channel
MAD, Q4), smoothed while a decision runs (restarted at a new one), mapped
linearly from the user's rest level (0) to the running class's typical
level (1.0), both from the weights module's speed block
(`device.model_blocks.load_speed`), clamped to PROP_MIN_PCT % .. SPEED_MAX_Q8;
1.0 without a block or with PROPORTIONAL 0.
"""

from array import array


ONSET_Q14_MAX = 32 * 16384     # evidence threshold ceiling (Q14: 32 windows of full confidence)
SPEED_ONE_Q8 = 256             # speed fraction 1.0: the motion's configured speed
SPEED_MAX_Q8 = 1024            # 4x the configured speed (the slew step caps it first)
SPEED_SMOOTH_SHIFT = 2         # level smoothing: 1/4 of the new window per window (about 4 windows)



def actions_for(class_names, cfg):
    """bytearray: motion of each class of the model (by name), and the rest index.
    Raises ValueError naming a class the configuration has no motion for."""
    acts = bytearray(len(class_names))
    rest = -1
    for i in range(len(class_names)):
        name = class_names[i]
        if name not in cfg.CLASS_ACTIONS:
            raise ValueError("model class %r (index %d) has no motion in hand_config.CLASS_ACTIONS"
                             % (name, i))
        acts[i] = cfg.CLASS_ACTIONS[name]
        if name == cfg.REST_NAME:
            rest = i
    if rest < 0:
        raise ValueError("model classes %r have no %r class" % (class_names, cfg.REST_NAME))
    return acts, rest


class Smoother:
    """Majority vote + onset debounce + confidence gate over class indices.
    After `step`: `out` the smoothed class, `gated` this window's decision
    after the confidence gate, `run` how many windows in a row it has held."""

    def __init__(self, n_classes, rest, vote_n, onset_k, conf_min_q14, onset_q14=0):
        if not 1 <= vote_n <= 32:
            raise ValueError("VOTE_N %r outside 1..32" % (vote_n,))
        if not 1 <= onset_k <= vote_n:
            raise ValueError("ONSET_K %r outside 1..VOTE_N (%d)" % (onset_k, vote_n))
        if not 0 <= conf_min_q14 <= 16384:
            raise ValueError("CONF_MIN_Q14 %r outside 0..16384" % (conf_min_q14,))
        if not 0 <= rest < n_classes <= 255:
            raise ValueError("rest class %r / %r classes out of range" % (rest, n_classes))
        if not 0 <= onset_q14 <= ONSET_Q14_MAX:
            raise ValueError("onset evidence %r outside 0..%d (Q14)" % (onset_q14, ONSET_Q14_MAX))
        self.onset_q14 = onset_q14
        self.ev = array("i", bytes(4 * n_classes))     # evidence per class (Q14), onset_q14 > 0
        self.n_classes = n_classes
        self.rest = rest
        self.n = vote_n
        self.k = onset_k
        self.conf_min = conf_min_q14
        self.hist = bytearray(vote_n)
        self.counts = array("i", bytes(4 * n_classes))
        self.reset()

    def reset(self):
        """Forget the history: output rest, every vote rest."""
        r = self.rest
        for i in range(self.n):
            self.hist[i] = r
        for c in range(self.n_classes):
            self.counts[c] = 0
        self.counts[r] = self.n
        for c in range(self.n_classes):
            self.ev[c] = 0
        self._i = 0
        self.gated = r
        self.run = 0
        self.out = r

    def _fill(self, c):
        for i in range(self.n):
            self.hist[i] = c
        for j in range(self.n_classes):
            self.counts[j] = 0
        self.counts[c] = self.n

    def step(self, cls, conf_q14):
        """One window's raw class and confidence (Q14) -> smoothed class."""
        if not 0 <= cls < self.n_classes:
            raise ValueError("class index %r outside 0..%d" % (cls, self.n_classes - 1))
        r = self.rest
        t = cls if conf_q14 >= self.conf_min else r
        i = self._i
        self.counts[self.hist[i]] -= 1
        self.hist[i] = t
        self.counts[t] += 1
        i += 1
        self._i = 0 if i == self.n else i
        if t == self.gated:
            if self.run < 1000:
                self.run += 1
        else:
            self.gated = t
            self.run = 1
        cur = self.out
        if cur != r and 2 * self.counts[cur] <= self.n:
            cur = r                              # lost its majority: stop
        thr = self.onset_q14
        if thr:
            ev = self.ev                         # conf_q14: 0..16384 (the classifier's)
            for j in range(self.n_classes):
                if j != t:
                    v = ev[j] - conf_q14
                    ev[j] = v if v > 0 else 0
            if t != r:
                v = ev[t] + conf_q14
                ev[t] = v if v < thr else thr
            go = ev[t] >= thr
        else:
            go = self.run >= self.k
        if cur == r and t != r and go:
            cur = t                              # onset: K agreeing windows, or the evidence
            self._fill(t)
            if thr:
                for j in range(self.n_classes):
                    self.ev[j] = 0
        self.out = cur
        return cur


class Speed:
    """Contraction level -> speed fraction (Q8; see the module docstring).
    `q8` the last fraction, `level` the smoothed mean activity (Q4 counts)."""

    def __init__(self, n_classes, rest, block, cfg):
        self.on = bool(cfg.PROPORTIONAL) and block is not None
        self.min_q8 = cfg.PROP_MIN_PCT * SPEED_ONE_Q8 // 100
        rest_q4, lv = block if block is not None else (0, (0,) * n_classes)
        if len(lv) != n_classes or min(lv + (rest_q4,)) < 0 or max(lv + (rest_q4,)) >= 1 << 21:
            raise ValueError("speed block: one level per class (%d), each 0..2**21-1 (Q4)" % n_classes)
        self.rest_q4 = rest_q4
        self.levels = array("i", lv)
        self.rest = rest
        self.reset()

    def reset(self):
        """Forget the level (the next window starts it afresh)."""
        self.cls = -1
        self.level = 0
        self.q8 = SPEED_ONE_Q8

    def step(self, cls, activity):
        """This window's speed fraction (Q8) for decision `cls` and `activity`
        (per-channel MAD, Q4 counts, each 0..2**21)."""
        if not self.on:
            return SPEED_ONE_Q8
        n = len(activity)
        a = 0
        for c in range(n):
            a += activity[c]
        a = a // n if n else 0
        if cls != self.cls:
            self.cls = cls
            self.level = a
        else:
            self.level += (a - self.level) >> SPEED_SMOOTH_SHIFT
        lo = self.rest_q4
        hi = self.levels[cls]
        if cls == self.rest or hi <= lo:
            q = SPEED_ONE_Q8
        else:
            lv = self.level
            q = SPEED_ONE_Q8 * (lv - lo) // (hi - lo) if lv > lo else 0
            if q < self.min_q8:
                q = self.min_q8
            elif q > SPEED_MAX_Q8:
                q = SPEED_MAX_Q8
        self.q8 = q
        return q
