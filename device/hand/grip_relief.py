"""The grip relief of `device.hand.motion.Motion` (its module doc): an armed
relief backs the servo of a region pressed above GRIP_FORCE_LIMIT_MN off
toward open, `Motion.limit` (this module's `limit`, bound as the method)."""


def limit(self, f):
    """One window of the armed relief of `self` (a Motion) at forces `f` (mN per region)."""
    # an armed relief: back a servo whose region is above the limit off toward open
    g = self.relief
    c = self.cfg
    lim = c.GRIP_FORCE_LIMIT_MN
    a0 = False
    a1 = False
    for r in range(self.regions):
        if f[r] > lim:
            if c.REGION_SERVO[r] == 0:
                a0 = True
            else:
                a1 = True
            if f[r] > lim * 6 // 5:
                g[3] = 1                # far enough above the limit to act on
    if not g[3]:
        return
    if not (a0 or a1):
        g[2] = 0                        # within the limit: the entry is done
        return
    s = self.servos
    h = self.hand
    st = max(1, h.close_step * h.slow_q8 >> 8)
    on = False
    for i in range(2):
        k = g[i]
        if (a0 if i == 0 else a1) and k > 0:
            d = st if st < k else k
            g[i] = k - d
            sv = 1 if h.open_dd[i] > h.closed_dd[i] else -1
            p = s.pos[i]
            if (s.target[i] - p) * sv < d:
                s.set_target(i, p + sv * d)
            if k - d > 0:
                on = True
    if not on:
        g[2] = 0                        # the budget is spent (an FSR that does not follow)
