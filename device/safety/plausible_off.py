"""The plausibility check of weights without a PLAUS_* block: every window passes
(`device.safety.plausible.Plausible`'s interface, none of its code)."""


class Plausible:
    """`check` always returns -1 (plausible); `reason` stays 0."""

    def __init__(self, model):
        self.on = False
        self.channel = -1
        self.reason = 0

    def check(self, clf, qstats, cls):
        return -1
