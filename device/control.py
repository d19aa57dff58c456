"""Decision smoothing and gesture -> motion, with the grip force limit.

`Smoother` (per window, class indices):
1. a window whose confidence is below CONF_MIN_Q14 counts as rest;
2. the last VOTE_N such decisions are kept; a movement that is running goes
   on while it holds a strict majority of them, and stops (rest) as soon as
   it loses it;
3. from rest, a movement starts when the last ONSET_K decisions agree on it;
   the vote history is then filled with it, so a single stray window does
   not stop it and a release takes ceil(VOTE_N / 2) rest windows.
Added delay (windows of `hop`): onset ONSET_K, release ceil(VOTE_N / 2).

`Hand` turns the decision into servo targets each window: open / grasp move
thumb and fingers toward OPEN_DD / CLOSED_DD, wrist_cw / wrist_ccw turn the
wrist toward WRIST_CW_DD / WRIST_CCW_DD, at speed x hop per window; any
other decision stops every servo where it is. Closing stops when any region
reaches GRIP_FORCE_LIMIT_MN and stays stopped while grasp is held; above
GRIP_SLOW_MN it closes at GRIP_SLOW_PCT of its speed, so the force sensed one
window late overshoots the limit by less.
Optional proportional speed scales the step by contraction strength.
"""

from array import array

from device import hand_config as hc
from device.servo import Servos

_hand_update = None     # device.control_viper.hand_update once the first Hand is built (False: none)


def _twin():
    # imported late: on a board compiling device/ from .py the App's ring is
    # allocated before this compile fragments the heap
    global _hand_update
    if _hand_update is None:
        try:
            from device.control_viper import hand_update as f
        except (ImportError, SyntaxError):     # CPython, or a port without viper
            f = False
        _hand_update = f
    return _hand_update or None

_STOP = hc.ACTION_STOP
_OPEN = hc.ACTION_OPEN
_CLOSE = hc.ACTION_CLOSE
_CW = hc.ACTION_CW
_CCW = hc.ACTION_CCW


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

    def __init__(self, n_classes, rest, vote_n, onset_k, conf_min_q14):
        if not 1 <= vote_n <= 32:
            raise ValueError("VOTE_N %r outside 1..32" % (vote_n,))
        if not 1 <= onset_k <= vote_n:
            raise ValueError("ONSET_K %r outside 1..VOTE_N (%d)" % (onset_k, vote_n))
        if not 0 <= conf_min_q14 <= 16384:
            raise ValueError("CONF_MIN_Q14 %r outside 0..16384" % (conf_min_q14,))
        if not 0 <= rest < n_classes <= 255:
            raise ValueError("rest class %r / %r classes out of range" % (rest, n_classes))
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
        if cur == r and t != r and self.run >= self.k:
            cur = t                              # onset: K agreeing windows
            self._fill(t)
        self.out = cur
        return cur


class Hand:
    """Gesture -> servo targets. `limited` is True while closing is blocked by
    the force limit; `scale_q8` the last speed scale (256 = full speed)."""

    def __init__(self, cfg, servos, hop_us):
        if not 10 <= hop_us <= 500000:
            raise ValueError("hop_us %r outside 10..500000 us" % (hop_us,))
        self.servos = servos

        def per_window(ddps):
            # deci-degrees per window; < 2**30 for ddps <= 20000, hop <= 500000 us
            return max(1, (ddps * (hop_us // 10) + 50000) // 100000)

        self.close_step = per_window(cfg.CLOSE_SPEED_DDPS)
        self.open_step = per_window(cfg.OPEN_SPEED_DDPS)
        self.wrist_step = per_window(cfg.WRIST_SPEED_DDPS)
        self.open_dd = array("i", cfg.OPEN_DD)
        self.closed_dd = array("i", cfg.CLOSED_DD)
        self.cw_dd = cfg.WRIST_CW_DD
        self.ccw_dd = cfg.WRIST_CCW_DD
        self.limit_mn = cfg.GRIP_FORCE_LIMIT_MN
        self.slow_mn = cfg.GRIP_SLOW_MN
        self.slow_q8 = cfg.GRIP_SLOW_PCT * 256 // 100
        self.proportional = cfg.PROPORTIONAL
        self.prop_min_q8 = cfg.PROP_MIN_PCT * 256 // 100
        self.act_lo = cfg.ACT_REST_Q4
        self.act_hi = cfg.ACT_FULL_Q4
        self.limited = False
        self.scale_q8 = 256
        # the tables of the viper twin of `update` (device/control_viper.py), used only
        # for `Servos` with >= 3 servos and every value in 0..2**22 (products with a
        # Q8 scale stay below 2**30; fixed after construction)
        tab = [self.close_step, self.open_step, self.wrist_step, self.open_dd[0], self.open_dd[1],
               self.closed_dd[0], self.closed_dd[1], self.cw_dd, self.ccw_dd, self.limit_mn,
               self.slow_mn, self.slow_q8, 1 if self.proportional else 0, self.prop_min_q8,
               self.act_lo, self.act_hi, servos.n if isinstance(servos, Servos) else 0]
        fast = _twin()
        ok = (fast is not None and isinstance(servos, Servos) and servos.n >= 3
              and min(tab) >= 0 and max(tab) < 1 << 22 and self.act_hi > self.act_lo)
        self._fast = fast if ok else None
        self._tab = array("i", tab)
        self._st = array("i", (0, 256))
        self._lim = array("i", list(servos.lo) + list(servos.hi)) if ok else None

    def speed_q8(self, activity):
        """Speed scale from contraction strength: mean of `activity` (per-channel
        MAD, Q4 counts) between ACT_REST_Q4 and ACT_FULL_Q4 -> PROP_MIN_PCT..100 %
        as Q8 (256 = full speed)."""
        n = len(activity)
        s = 0
        for c in range(n):
            s += activity[c]
        a = s // n if n else 0
        lo = self.act_lo
        hi = self.act_hi
        if a <= lo:
            return self.prop_min_q8
        if a >= hi:
            return 256
        m = self.prop_min_q8
        return m + (256 - m) * (a - lo) // (hi - lo)

    def _toward(self, i, goal, step):
        s = self.servos
        p = s.pos[i]
        if goal > p:
            p = p + step if p + step < goal else goal
        elif goal < p:
            p = p - step if p - step > goal else goal
        s.set_target(i, p)

    def update(self, action, forces, activity):
        """One window: `action` (hand_config.ACTION_*), `forces` per region (mN),
        `activity` per channel (Q4 counts, used only when PROPORTIONAL)."""
        s = self.servos
        fast = self._fast
        if fast is not None:        # the same targets and state in one viper call
            st = self._st
            st[0] = 1 if self.limited else 0
            fast(self._tab, st, action, forces, activity, s.pos, s.target, self._lim)
            self.limited = st[0] == 1
            self.scale_q8 = st[1]
            return
        s.hold()
        top = 0
        for r in range(len(forces)):
            if forces[r] > top:
                top = forces[r]
        if action != _CLOSE:
            self.limited = False
        elif top >= self.limit_mn:
            self.limited = True
        q = self.speed_q8(activity) if self.proportional else 256
        self.scale_q8 = q
        if action == _OPEN:
            st = max(1, self.open_step * q >> 8)
            self._toward(0, self.open_dd[0], st)
            self._toward(1, self.open_dd[1], st)
        elif action == _CLOSE:
            if not self.limited:
                if top >= self.slow_mn:
                    q = q * self.slow_q8 >> 8
                st = max(1, self.close_step * q >> 8)
                self._toward(0, self.closed_dd[0], st)
                self._toward(1, self.closed_dd[1], st)
        elif action == _CW or action == _CCW:
            st = max(1, self.wrist_step * q >> 8)
            self._toward(2, self.cw_dd if action == _CW else self.ccw_dd, st)

    def stop(self):
        """Stop every servo where it is (hold state)."""
        self.limited = False
        self.servos.hold()
