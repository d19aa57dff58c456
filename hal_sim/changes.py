"""Everyday changes a hand must survive, as modifications of a `Subject`.

`Changes(...).apply(subject)` returns a changed copy (the original is kept);
`World(changes=...)`, `simulate_recording(changes=...)` and the
`python -m hal_sim` options below use it. Each change is seeded by the
subject (and day), so the same options always give the same signal.

  --shift-mm MM    electrode shift after re-donning: each electrode moves MM
                   towards its neighbour and sees a mix of the two patterns
                   (weight MM / SPACING_MM; negative = the other way)
  --drift-hours H  skin-electrode impedance after H hours of wear (sweat):
                   per-electrode gain drift (log sd DRIFT_LOG_SD_PER_SQRT_H x
                   sqrt(H); 0.069 at 5 minutes: the sim then measures 0.06 between
                   its two blocks, 3DC 0.05 (0.007-0.11)),
                   gain up to +10 %, noise and mains pickup down to -30 %
  --fatigue F      muscle fatigue 0..1: spectrum down (median frequency
                   -25 % at 1), amplitude up (+40 %), more fluctuation
  --arm POS        side (as trained), front (forearm held out) or up
                   (overhead): gravity load adds tonic activity at rest and
                   changes the gesture patterns (limb-position effect)
  --day N          day N >= 2: a new donning on another day (random shift of a
                   few mm, new electrode gains, other rest level and patterns);
                   retrain on that day to recover
"""

import numpy as np

SPACING_MM = 20.0                 # distance over which an electrode takes its neighbour's place
DRIFT_LOG_SD_PER_SQRT_H = 0.24    # per-electrode log gain drift, x sqrt(hours)
DRIFT_GAIN_UP = 0.10              # mean gain increase after an hour or more
DRIFT_NOISE_DOWN = 0.30           # noise / mains pickup decrease after an hour or more
FATIGUE_MDF_DROP = 0.25           # spectrum corners x (1 - this x fatigue)
FATIGUE_AMP_UP = 0.40             # active patterns x (1 + this x fatigue)
FATIGUE_FLUCT_UP = 0.5            # fluctuation CV x (1 + this x fatigue)
ARM_LOAD = {"side": 0.0, "front": 0.6, "up": 1.0}
ARM_TONIC = 0.03                  # extra tonic activation (fraction of MVC) at full load
ARM_PATTERN_LOG_SD = 0.15         # pattern change at full load (lognormal sigma)
DAY_SHIFT_MM_SD = 4.0
DAY_GAIN_LOG_SD = 0.20
DAY_REST_LOG_SD = 0.20
DAY_PATTERN_LOG_SD = 0.12

OPTIONS = (("shift_mm", "--shift-mm", float, 0.0, "MM",
            "electrode shift after re-donning, mm (a mix of the neighbouring pattern)"),
           ("drift_hours", "--drift-hours", float, 0.0, "H",
            "skin-electrode impedance drift after H hours of wear (sweat: gain and noise change)"),
           ("fatigue", "--fatigue", float, 0.0, "F", "muscle fatigue 0..1 (spectrum down, amplitude up)"),
           ("arm", "--arm", str, "side", "POS", "arm position: side (as trained), front or up (gravity load)"),
           ("day", "--day", int, 1, "N", "day N: a new donning on another day (1 = the training day)"))


class Changes:
    """A set of everyday changes (all off by default)."""

    def __init__(self, shift_mm=0.0, drift_hours=0.0, fatigue=0.0, arm="side", day=1):
        self.shift_mm = float(shift_mm)
        self.drift_hours = float(drift_hours)
        self.fatigue = float(fatigue)
        self.arm = str(arm)
        self.day = int(day)
        if not abs(self.shift_mm) <= 2 * SPACING_MM:
            raise ValueError("--shift-mm must be within +/-%g mm, got %r" % (2 * SPACING_MM, shift_mm))
        if not 0.0 <= self.drift_hours <= 24.0:
            raise ValueError("--drift-hours must be 0..24, got %r" % (drift_hours,))
        if not 0.0 <= self.fatigue <= 1.0:
            raise ValueError("--fatigue must be 0..1, got %r" % (fatigue,))
        if self.arm not in ARM_LOAD:
            raise ValueError("--arm must be one of %s, got %r" % (", ".join(ARM_LOAD), arm))
        if self.day < 1:
            raise ValueError("--day must be >= 1, got %r" % (day,))

    @property
    def active(self):
        return bool(self.shift_mm or self.drift_hours or self.fatigue or self.arm != "side" or self.day > 1)

    def describe(self):
        parts = []
        if self.shift_mm:
            parts.append("electrodes shifted %+g mm" % self.shift_mm)
        if self.drift_hours:
            parts.append("%g h impedance drift" % self.drift_hours)
        if self.fatigue:
            parts.append("fatigue %.2f" % self.fatigue)
        if self.arm != "side":
            parts.append("arm %s" % self.arm)
        if self.day > 1:
            parts.append("day %d" % self.day)
        return ", ".join(parts) if parts else "no changes"

    def as_dict(self):
        return {k: getattr(self, k) for k, *_ in OPTIONS}

    def apply(self, subject):
        """Changed copy of `subject` (the same object if nothing is on)."""
        if not self.active:
            return subject
        s = subject
        rng = np.random.default_rng(np.random.SeedSequence([0xC4A6E, int(s.seed), self.day]))
        day_rng = np.random.default_rng(np.random.SeedSequence([0xDA7, int(s.seed), self.day]))
        xt, gain = s.crosstalk.copy(), s.channel_gain.copy()
        noise, mains = s.noise_uv.copy(), s.mains_uv.copy()
        pat, fl, fh, fluct = s.patterns.copy(), s.fl_hz.copy(), s.fh_hz.copy(), s.fluct_cv
        c = len(gain)
        shift = self.shift_mm
        if self.day > 1:
            shift += day_rng.normal(0.0, DAY_SHIFT_MM_SD)
            gain *= np.exp(day_rng.normal(0.0, DAY_GAIN_LOG_SD, c))
            pat[0] *= np.exp(day_rng.normal(0.0, DAY_REST_LOG_SD))
            pat[1:] *= np.exp(day_rng.normal(0.0, DAY_PATTERN_LOG_SD, pat[1:].shape))
        if shift:
            w = min(abs(shift) / SPACING_MM, 1.0)
            nb = np.roll(np.arange(c), -1 if shift > 0 else 1)
            xt = (1.0 - w) * xt + w * xt[nb]
        if self.drift_hours:
            h = self.drift_hours
            gain *= np.exp(rng.normal(0.0, DRIFT_LOG_SD_PER_SQRT_H * np.sqrt(h), c))
            gain *= 1.0 + DRIFT_GAIN_UP * min(h, 1.0)
            noise *= 1.0 - DRIFT_NOISE_DOWN * min(h, 1.0)
            mains *= 1.0 - DRIFT_NOISE_DOWN * min(h, 1.0)
        if self.fatigue:
            f = self.fatigue
            fl *= 1.0 - FATIGUE_MDF_DROP * f
            fh *= 1.0 - FATIGUE_MDF_DROP * f
            pat[1:] *= 1.0 + FATIGUE_AMP_UP * f
            fluct *= 1.0 + FATIGUE_FLUCT_UP * f
        load = ARM_LOAD[self.arm]
        if load:
            arm_rng = np.random.default_rng(np.random.SeedSequence([0xA2E, int(s.seed), int(10 * load)]))
            pat = pat * np.exp(load * arm_rng.normal(0.0, ARM_PATTERN_LOG_SD, pat.shape))
            pat = np.sqrt(pat ** 2 + (load * ARM_TONIC) ** 2)     # tonic holding activity, every gesture
        return s.replace(crosstalk=xt, channel_gain=gain, noise_uv=noise, mains_uv=mains,
                         patterns=np.clip(pat, 0.0, 0.95), fl_hz=fl, fh_hz=fh, fluct_cv=fluct,
                         name="%s (%s)" % (s.name, self.describe()))


def add_arguments(parser):
    """The everyday-change options, as one argparse group."""
    g = parser.add_argument_group("everyday changes (off by default; see hal_sim/changes.py)")
    for dest, flag, kind, default, metavar, text in OPTIONS:
        g.add_argument(flag, dest=dest, type=kind, default=default, metavar=metavar,
                       help="%s (default %s)" % (text, default))
    return g


def from_args(args):
    """Changes from parsed options (ValueError naming a bad option)."""
    return Changes(**{dest: getattr(args, dest) for dest, *_ in OPTIONS})
