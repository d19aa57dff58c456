"""Seeded simulated subjects: who wears the electrodes and how they move.

A subject fixes everything that stays the same while the electrodes stay on:
per-gesture activation of three forearm muscle groups, the crosstalk of each
muscle into each electrode pair, electrode gains, the spectral shape of each
muscle's surface EMG, onset/offset ramp times and the noise floor of the front
end. `Subject.from_seed(n)` draws a subject from the population below; the same
seed always gives the same subject. The default weights are trained on
subject `DEFAULT_SUBJECT`.

Muscles (and the electrode pair over each, channel i over muscle i):
  0 "flexor"   finger/wrist flexors (flexor digitorum superficialis, ventral)
  1 "extensor" finger/wrist extensors (extensor digitorum, dorsal)
  2 "rotator"  proximal radial group (brachioradialis / pronator teres /
               supinator), active in forearm rotation
Activation is a fraction of the maximal voluntary contraction (MVC, 0..1).
"""

import numpy as np

from device import config

DEFAULT_SUBJECT = 1
MUSCLES = ("flexor", "extensor", "rotator")
CLASS_NAMES = config.CLASS_NAMES          # ("rest", "open", "grasp", "wrist_cw", "wrist_ccw")

# population mean activation (fraction of MVC) per gesture x muscle
BASE_PATTERNS = {
    "rest":      (0.012, 0.012, 0.012),   # tonic background
    "open":      (0.08, 0.50, 0.12),      # finger extension
    "grasp":     (0.55, 0.20, 0.16),      # finger flexion with extensor co-contraction
    "wrist_cw":  (0.10, 0.28, 0.45),      # supination: rotator + extensors
    "wrist_ccw": (0.32, 0.07, 0.42),      # pronation: rotator + flexors
}

# between-subject spread
PATTERN_SPREAD = 0.40         # lognormal sigma of each active pattern entry
CROSSTALK_RANGE = (0.05, 0.45)    # fraction of muscle j seen by electrode i != j
CHANNEL_GAIN_RANGE = (0.5, 2.0)   # electrode placement / skin impedance (V/V)
MVC_UV_RANGE = (250.0, 400.0)     # surface EMG RMS at 100 % MVC, microvolts
FL_HZ_RANGE = (45.0, 70.0)        # low corner of the EMG spectrum (Shwedyk model)
FH_HZ_RANGE = (110.0, 160.0)      # high corner of the EMG spectrum
RAMP_ON_MS_RANGE = (50.0, 110.0)  # onset ramp (raised cosine), ms
RAMP_OFF_MS_RANGE = (60.0, 120.0) # offset ramp, ms
NOISE_UV_RANGE = (1.0, 2.0)       # input-referred amplifier + electrode noise RMS, uV
MAINS_UV_RANGE = (1.5, 5.0)       # residual 50 Hz after the notch, uV amplitude
OFFSET_UV_RANGE = (-40.0, 40.0)   # residual DC offset after the AC coupling, uV
WANDER_UV_RANGE = (2.0, 6.0)      # baseline wander amplitude (0.1-0.6 Hz), uV
ARTIFACT_UV_RANGE = (3.0, 15.0)   # motion artefact at a gesture change, uV

# within-subject (per repetition) variability
REP_FORCE_RANGE = (0.6, 1.4)      # overall effort of one repetition (x pattern)
REP_JITTER = 0.15                 # lognormal sigma per muscle per repetition
FLUCT_CV = 0.10                   # slow force fluctuation (0.3-3 Hz), coefficient of variation

# a drawn subject is kept only if its gestures are distinguishable
MIN_PATTERN_DISTANCE = 0.55       # log-ratio distance between active gestures (see below)
MIN_REST_RATIO = 5.0              # weakest active gesture / rest, channel RMS
MAX_DRAWS = 200


class Subject:
    """All subject-level parameters (arrays over gestures G, muscles M, channels C)."""

    def __init__(self, seed, patterns, crosstalk, channel_gain, mvc_uv, fl_hz, fh_hz,
                 ramp_on_ms, ramp_off_ms, noise_uv, mains_uv, offset_uv, wander_uv,
                 artifact_uv, class_names=CLASS_NAMES, muscles=MUSCLES):
        self.seed = seed
        self.class_names = tuple(class_names)
        self.muscles = tuple(muscles)
        self.patterns = np.asarray(patterns, dtype=float)      # [G, M] fraction of MVC
        self.crosstalk = np.asarray(crosstalk, dtype=float)    # [C, M] electrode i sees muscle j
        self.channel_gain = np.asarray(channel_gain, dtype=float)  # [C]
        self.mvc_uv = np.asarray(mvc_uv, dtype=float)          # [M] uV RMS at MVC
        self.fl_hz = np.asarray(fl_hz, dtype=float)            # [M]
        self.fh_hz = np.asarray(fh_hz, dtype=float)            # [M]
        self.ramp_on_ms = float(ramp_on_ms)
        self.ramp_off_ms = float(ramp_off_ms)
        self.noise_uv = np.asarray(noise_uv, dtype=float)      # [C]
        self.mains_uv = np.asarray(mains_uv, dtype=float)      # [C]
        self.offset_uv = np.asarray(offset_uv, dtype=float)    # [C]
        self.wander_uv = np.asarray(wander_uv, dtype=float)    # [C]
        self.artifact_uv = np.asarray(artifact_uv, dtype=float)  # [C]
        g, m = self.patterns.shape
        if g != len(self.class_names) or m != len(self.muscles):
            raise ValueError("patterns must be [%d gestures, %d muscles], got %s"
                             % (len(self.class_names), len(self.muscles), self.patterns.shape))

    @property
    def channels(self):
        return self.crosstalk.shape[0]

    def gesture_index(self, name):
        try:
            return self.class_names.index(name)
        except ValueError:
            raise ValueError("unknown gesture %r (known: %s)" % (name, ", ".join(self.class_names))) from None

    def mixing_uv(self):
        """[C, M] microvolts at electrode i per unit (activation x carrier) of muscle j."""
        return self.crosstalk * self.channel_gain[:, None] * self.mvc_uv[None, :]

    def channel_rms_uv(self):
        """[G, C] expected EMG RMS per gesture and channel (uV, noise excluded)."""
        mix = self.mixing_uv()
        # independent carriers: powers add
        return np.sqrt((self.patterns ** 2) @ (mix ** 2).T)

    def separation(self):
        """(min distance between active gestures, min active/rest RMS ratio).
        Distance: log channel-RMS patterns with their mean removed (so effort,
        which scales all channels alike, does not count), Euclidean."""
        rms = self.channel_rms_uv() + np.sqrt(self.noise_uv ** 2 + self.mains_uv ** 2 / 2)[None, :]
        lg = np.log(rms)
        act = lg[1:] - lg[1:].mean(axis=1, keepdims=True)
        d = np.inf
        for i in range(len(act)):
            for j in range(i + 1, len(act)):
                d = min(d, float(np.linalg.norm(act[i] - act[j])))
        ratio = float((rms[1:].mean(axis=1) / rms[0].mean()).min())
        return d, ratio

    @classmethod
    def from_seed(cls, seed=DEFAULT_SUBJECT):
        """Draw subject `seed` (int >= 0). Draws whose gestures are not
        distinguishable (see `separation`) are rejected and redrawn from the
        same seeded stream, so the result is still a function of `seed`."""
        if not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError("subject seed must be an integer >= 0, got %r" % (seed,))
        rng = np.random.default_rng(np.random.SeedSequence([0x5B1EC7, int(seed)]))
        base = np.array([BASE_PATTERNS[n] for n in CLASS_NAMES])
        g, m = base.shape
        c = m
        for _ in range(MAX_DRAWS):
            pat = base * np.exp(rng.normal(0.0, PATTERN_SPREAD, base.shape))
            pat[0] = base[0] * np.exp(rng.normal(0.0, 0.2, m))
            pat = np.clip(pat, 0.0, 0.9)
            xt = rng.uniform(*CROSSTALK_RANGE, (c, m))
            np.fill_diagonal(xt, 1.0)
            subj = cls(
                int(seed), pat, xt,
                channel_gain=rng.uniform(*CHANNEL_GAIN_RANGE, c),
                mvc_uv=rng.uniform(*MVC_UV_RANGE, m),
                fl_hz=rng.uniform(*FL_HZ_RANGE, m),
                fh_hz=rng.uniform(*FH_HZ_RANGE, m),
                ramp_on_ms=rng.uniform(*RAMP_ON_MS_RANGE),
                ramp_off_ms=rng.uniform(*RAMP_OFF_MS_RANGE),
                noise_uv=rng.uniform(*NOISE_UV_RANGE, c),
                mains_uv=rng.uniform(*MAINS_UV_RANGE, c),
                offset_uv=rng.uniform(*OFFSET_UV_RANGE, c),
                wander_uv=rng.uniform(*WANDER_UV_RANGE, c),
                artifact_uv=rng.uniform(*ARTIFACT_UV_RANGE, c))
            d, ratio = subj.separation()
            if d >= MIN_PATTERN_DISTANCE and ratio >= MIN_REST_RATIO:
                return subj
        raise RuntimeError("subject %d: no distinguishable draw in %d tries" % (seed, MAX_DRAWS))

    def describe(self):
        lines = ["subject %d: ramps on %.0f ms / off %.0f ms" % (self.seed, self.ramp_on_ms, self.ramp_off_ms)]
        rms = self.channel_rms_uv()
        for gi, name in enumerate(self.class_names):
            lines.append("  %-10s activation %s  channel RMS %s uV" % (
                name, np.array2string(self.patterns[gi], precision=2),
                np.array2string(rms[gi], precision=0)))
        return "\n".join(lines)
