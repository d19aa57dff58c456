"""Gesture -> motion, with the grip force limit (the decision smoothing,
`Smoother`, `Speed` and `actions_for`, is in `device.hand.decision`,
re-exported here).

`Hand` turns the decision into servo targets each window: open / grasp move
thumb and fingers toward OPEN_DD / CLOSED_DD, wrist_cw / wrist_ccw turn the
wrist toward WRIST_CW_DD / WRIST_CCW_DD, at speed x hop per window; any
other decision stops every servo where it is. Closing stops when any region
reaches GRIP_FORCE_LIMIT_MN and stays stopped while grasp is held; above
GRIP_SLOW_MN it closes at GRIP_SLOW_PCT of its speed, so the force sensed one
window late overshoots the limit by less.
The step is scaled by a speed fraction (Q8, 256 = 1.0: the configured
speed) from `Speed` (proportional speed, docs/control.md) and never exceeds
the servo's slew step per window.
"""

from array import array

from device import hand_config as hc
from device.hand.decision import (ONSET_Q14_MAX, SPEED_MAX_Q8, SPEED_ONE_Q8,  # noqa: F401
                                  SPEED_SMOOTH_SHIFT, Smoother, Speed, actions_for)
from device.hand.servo import Servos

_hand_update = None     # device.hand.control_viper.hand_update once the first Hand is built (False: none)


def _twin():
    # imported late: on a board compiling device/ from .py the App's ring is
    # allocated before this compile fragments the heap
    global _hand_update
    if _hand_update is None:
        try:
            from device.hand.control_viper import hand_update as f
        except (ImportError, SyntaxError):     # CPython, or a port without viper
            f = False
        _hand_update = f
    return _hand_update or None

_STOP = hc.ACTION_STOP
_OPEN = hc.ACTION_OPEN
_CLOSE = hc.ACTION_CLOSE
_CW = hc.ACTION_CW
_CCW = hc.ACTION_CCW


class Hand:
    """Gesture -> servo targets. `limited` is True while closing is blocked by
    the force limit; `scale_q8` the last speed fraction (Q8, 256 = the
    configured speed)."""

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
        # the slew step per window of each servo: no speed fraction moves faster
        self.slew_step = array("i", [per_window(v) for v in cfg.SERVO_SLEW_DDPS])
        self.open_dd = array("i", cfg.OPEN_DD)
        self.closed_dd = array("i", cfg.CLOSED_DD)
        self.cw_dd = cfg.WRIST_CW_DD
        self.ccw_dd = cfg.WRIST_CCW_DD
        self.limit_mn = cfg.GRIP_FORCE_LIMIT_MN
        self.slow_mn = cfg.GRIP_SLOW_MN
        self.slow_q8 = cfg.GRIP_SLOW_PCT * 256 // 100
        self.limited = False
        self.scale_q8 = SPEED_ONE_Q8
        # the tables of the viper twin of `update` (device/hand/control_viper.py), used only
        # for `Servos` with >= 3 servos and every value in 0..2**22 (products with a
        # Q8 fraction <= SPEED_MAX_Q8 stay below 2**30; fixed after construction)
        tab = [self.close_step, self.open_step, self.wrist_step, self.open_dd[0], self.open_dd[1],
               self.closed_dd[0], self.closed_dd[1], self.cw_dd, self.ccw_dd, self.limit_mn,
               self.slow_mn, self.slow_q8, self.slew_step[0], self.slew_step[1], self.slew_step[2],
               servos.n if isinstance(servos, Servos) else 0]
        fast = _twin()
        ok = (fast is not None and isinstance(servos, Servos) and servos.n >= 3
              and min(tab) >= 0 and max(tab) < 1 << 22)
        self._fast = fast if ok else None
        self._tab = array("i", tab)
        self._st = array("i", (0, 256))
        self._lim = array("i", list(servos.lo) + list(servos.hi)) if ok else None

    def _toward(self, i, goal, step):
        s = self.servos
        p = s.pos[i]
        m = self.slew_step[i]
        if step > m:
            step = m
        if goal > p:
            p = p + step if p + step < goal else goal
        elif goal < p:
            p = p - step if p - step > goal else goal
        s.set_target(i, p)

    def update(self, action, forces, speed_q8=SPEED_ONE_Q8):
        """One window: `action` (hand_config.ACTION_*), `forces` per region (mN),
        `speed_q8` the speed fraction (Q8, `Speed.step`; clamped to 0..SPEED_MAX_Q8;
        the step is at least 1 deci-degree and at most the servo's slew step)."""
        q = speed_q8
        if q < 0:
            q = 0
        elif q > SPEED_MAX_Q8:
            q = SPEED_MAX_Q8
        s = self.servos
        fast = self._fast
        if fast is not None:        # the same targets and state in one viper call
            st = self._st
            st[0] = 1 if self.limited else 0
            fast(self._tab, st, action, forces, q, s.pos, s.target, self._lim)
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
        self.scale_q8 = q
        if action == _OPEN:
            st = max(1, self.open_step * q >> 8)
            self._toward(0, self.open_dd[0], st)
            self._toward(1, self.open_dd[1], st)
        elif action == _CLOSE:
            if not self.limited:
                if top >= self.slow_mn:     # near the limit: never faster than before
                    q = (q if q < SPEED_ONE_Q8 else SPEED_ONE_Q8) * self.slow_q8 >> 8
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
