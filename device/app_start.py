"""The life cycle entries of `device.app.App` (its module doc): `start`,
`resume` and `reset`, bound as its methods."""

from device.config import FAULT_NONE


def start(self, posture=None, hold_reason=FAULT_NONE):
    """Motors off, sampling on, servos at: `posture` if given (deci-degrees,
    inside every servo's travel, else ValueError); else the commanded
    posture if the servos already run; else the saved one
    (`self.posture.restore()`, rejected if outside a servo's travel);
    else limp until the user's first movement (module docstring).
    `hold_reason` != FAULT_NONE starts in hold."""
    s = self.servos
    m = self.motion
    if posture is None and not s.started:
        posture = self.posture.restore()
        wake = None
        if posture is not None:
            for i in range(s.n):
                if not s.lo[i] <= posture[i] <= s.hi[i]:
                    posture = None  # rejected, not clamped
                    break
        if posture is not None and not self.posture.trusted():
            wake = posture          # the servos may be ahead of the record: limp, and live
            posture = None          # there (not at SAFE_POSTURE_DD) at the first movement
        self.posture.booted()
        if posture is None:
            m.start(None, wake)     # no usable record: limp, nothing recorded
    if posture is not None:
        m.start(posture)
        self.posture.begin(s.pos)
    elif s.started:
        m.still()
        m.begin()
        self.posture.begin(s.pos)
    self._begin_sampling()
    if hold_reason != FAULT_NONE:
        self.fault(hold_reason)
    self.hal.status(2 if self.hold else 1)


def resume(self):
    """Run again (after streaming, idle or HIL) from the commanded posture:
    motion stopped, no posture change, hold state kept, the ring fed again."""
    if not self.servos.started:
        self.start()
        return
    self.motion.still()
    self.motion.begin()
    self._begin_sampling()
    self.hal.status(2 if self.hold else 1)


def reset(self):
    """A power-on without the power cut: hold cleared, the commanded
    posture kept (no jump), motors off, buffers cleared. Only code on the
    board calls it; no link command does."""
    self.motion.reset()
    self.hold = False
    self.hold_reason = FAULT_NONE
    self.start()
