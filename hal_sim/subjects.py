"""Seeded simulated subjects: who wears the electrodes and how they move.

A subject fixes everything that stays the same while the electrodes stay on:
per-gesture activation of three forearm muscle groups, the crosstalk of each
muscle into each electrode pair, electrode gains, the spectral shape of each
muscle's surface EMG, onset/offset ramp times and the noise floor of the front
end. `Subject.from_seed(n)` draws a subject calibrated to real EMG: channel
patterns, their spread between people, repetition-to-repetition effort and
pattern jitter, fluctuation and drift within a hold, rest activity and how
it differs between rest repetitions, at a session's start and just before a
movement, onset ramps, spectrum and mains share come from the 3DC recordings
(`hal_sim/calibration.py`, written by `python benchmarks/measure_3dc.py`;
`DEFAULT_SUBJECTS` span the 12 participants' range, some easy, some hard).
The same seed always gives the same subject. `Subject.easy()` (`--subject
easy`) is the default subject's anatomy with clean, steady contractions (no
reaction time, the same rest every time), for tests of the hand rather than
of the classifier; `Subject.legacy(n)` is the muscle-model population that is
not calibrated to 3DC (`--subject legacyN`). The default
weights are trained on subject `DEFAULT_SUBJECT`.

Calibrated subjects have one electrode pair per channel (channel i over
"muscle" i, the 3DC channels 0, 3, 7 around the forearm); the patterns are
per channel, so crosstalk is already in them (a small residual mixing stays).

Muscles (and the electrode pair over each, channel i over muscle i):
  0 "flexor"   finger/wrist flexors (flexor digitorum superficialis, ventral)
  1 "extensor" finger/wrist extensors (extensor digitorum, dorsal)
  2 "rotator"  proximal radial group (brachioradialis / pronator teres /
               supinator), active in forearm rotation
Activation is a fraction of the maximal voluntary contraction (MVC, 0..1).
"""

import numpy as np

from device import config
from hal_sim.calibration import MEASURED

# The population `benchmarks/sim_realism.py` scores (`python benchmarks/sim_population.py`):
# of seeds 1-40, the 18 whose median over 3 screening sessions (seeds of their own) lies inside
# the 3DC range on every measure of the report are kept (13 of the 22 rejected are harder than
# every participant: screening accuracy below 3DC's lowest, 0.860), and of those the 12 with the most
# margin to the ranges' ends and the median tolerances. The default subject is the one whose
# screening accuracy is nearest the 3DC median among those `python -m hal_sim --fast` never
# holds on a signal fault: seed 18, 0.9175 (3DC 0.915).
DEFAULT_SUBJECTS = (2, 3, 8, 9, 10, 11, 12, 18, 25, 26, 31, 35)
DEFAULT_SUBJECT = 18
EASY = "easy"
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
SESSION_GAIN_SPREAD = 0.10        # lognormal sigma of electrode gain per session (re-donning)

# --- calibrated population (3DC, see hal_sim/calibration.py) ---
# Taken from the measurements (MEASURED): patterns and their spread, subject
# level, rest spread between channels, mains share, effort and jitter ranges.
# Set so that benchmarks/sim_realism.py measures the simulated subjects like
# the 3DC participants (the sim-side measures are what is matched, since
# the physiology behind them is not observable): reaction, ramps, fluctuation,
# spectrum scale and mix, noise share and corner, bursts, overshoot. The
# co-contraction at direct gesture changes is not in 3DC (every elicitation
# starts from rest) and is a guess.
M = MEASURED
CAL_REST_UV = 15.0                # median rest RMS at the electrodes (all sources), uV
CAL_MVC_UV = 400.0                # RMS at activation 1.0 (sets the activation scale only), uV
CAL_NOISE_FRAC = 0.40             # share of the rest power that is amplifier/electrode noise
CAL_WANDER_UV = (1.0, 3.0)
CAL_LEVEL_CLIP = (-2.2, 1.2)      # subject level (log) within these x its sd (3DC: -2.5 .. +1.2)
CAL_RESID_CLIP = 1.5              # pattern residuals within +/- this x their sd
CAL_RATIO_MARGIN = (1.1, 0.85)    # drawn class RMS ratios within (1.1 x min, 0.85 x max) of 3DC (the measure reads higher)
CAL_RATIO_LOG_SHIFT = (0.041, 0.061, 0.089, -0.115)  # added to the mean log pattern of open, grasp, wrist_a,
                                  # wrist_b, so that the sim's rms_ratio medians (emg_stats, seeds 1-150)
                                  # match 3DC's 7.66, 6.61, 6.58, 8.64 (the drawn patterns alone read off)
CAL_MIN_DISTANCE = 0.40           # closest two gestures (rest included), log RMS over 3 channels;
                                  # 11 of the 12 3DC participants are at least this far apart (0.399;
                                  # one: 0.24)
CAL_SPECTRUM_SCALE = (0.88, 1.6)  # fl, fh x this (log-uniform): median frequency spread
CAL_FL_HZ, CAL_FH_HZ = 40.0, 125.0
CAL_RAMP_ON_MS = (300.0, 1500.0)  # onset ramp, ms: fast rise, slow settling ...
CAL_RAMP_POWER = 1.5              # ... progress 1 - (1 - t / ramp)^1.5 (65 % at half the ramp); 3DC's onset
                                  # ramps (232-744 ms) are gradual rises: a late start (reaction) would
                                  # raise the first 0.5 s error far above 3DC's
CAL_RAMP_OFF_MS = (150.0, 400.0)
CAL_REACTION_MS = (120.0, 270.0)  # from a prompt to the first change of activation (prompted sessions)
CAL_RAMP_LOG_SD = 0.25            # ramp duration per repetition (lognormal sigma)
CAL_FLUCT_COMMON = 0.75           # share of the fluctuation variance common to all muscles
CAL_FLUCT_CV = (0.18, 0.28)       # force fluctuation within a hold (CV) ...
CAL_FLUCT_HZ = (0.3, 6.0)         # ... made of sinusoids in this band (slow drift to tremor)
CAL_NOISE_CORNER_HZ = 35.0        # electrode noise: first-order low-pass (dry-electrode noise is low-frequency)
CAL_BURSTS_PER_MIN = (0.5, 4.0)   # rest twitches/artefacts (log-uniform), in CAL_BURST_SHARE of subjects
CAL_BURST_SHARE = 0.3
CAL_BURST_X = (1.5, 4.0)          # burst RMS, x the rest RMS
CAL_SPECTRAL_SPLIT = 0.3          # the two sources' spectra: x exp(-/+ this)
CAL_SPECTRAL_MIX_SD = 0.30        # share of the higher one per gesture and channel: 0.5 + N(0, this)
CAL_VARIATION_X = 1.25            # effort / jitter sd drawn in the 3DC range x this (measure_3dc reads them ~20 % low on sim)
CAL_OVERSHOOT = (0.2, 0.8)        # onset overshoot (x the rise), decays after the ramp
CAL_COCONTRACTION = (0.2, 0.6)    # extra activation of all muscles while changing gesture
CAL_DRIFT_BASE = (0.052, 0.031)  # late - early part of a hold (level sd, pattern) of the sim without
                                  # drift (ramp settling and fluctuation), emg_stats' measure
CAL_DRIFT_MEAN_BASE = (0.116, -0.123, -0.22)  # ... its level mean, per subject: a + b x ramp_on (s) +
                                  # c x overshoot (fit over subjects 1-12 without drift, 3 screening
                                  # sessions each; residual sd 0.018)
CAL_DRIFT_GAIN_S = 0.92           # drift between the measure's two parts per unit rate (s; DRIFT_TAU_S 3 s) ...
CAL_DRIFT_PATTERN_GAIN_S = 0.73   # ... and for the per-channel part: the value at which the sim's
                                  # hold_drift_pattern_log median (seeds 1-150) matches 3DC's 0.064
CAL_REST_SPAN = 0.8               # rest variation, pre-state sd and hold drift drawn over this share of
                                  # the 3DC spread
CAL_REST_JITTER_X = 1.35         # rest jitter sd drawn in the 3DC range x this (the measure reads the
                                  # sim's jitter low: at 1.35 its median matches 3DC's 0.086)
CAL_PRE_X = 0.95                  # pre-state sd drawn in the 3DC range x this (the measure reads the
                                  # sim's pre-state high: at 0.95 pre_log_dev's median is near 3DC's 0.28)


class Subject:
    """All subject-level parameters (arrays over gestures G, muscles M, channels C)."""

    def __init__(self, seed, patterns, crosstalk, channel_gain, mvc_uv, fl_hz, fh_hz,
                 ramp_on_ms, ramp_off_ms, noise_uv, mains_uv, offset_uv, wander_uv,
                 artifact_uv, class_names=CLASS_NAMES, muscles=MUSCLES, name=None,
                 effort_log_sd=None, rep_force_range=REP_FORCE_RANGE, jitter_log_sd=REP_JITTER,
                 fluct_cv=FLUCT_CV, fluct_hz=None, fluct_common=0.0, ramp_log_sd=0.0, overshoot=0.0, cocontraction=0.0,
                 session_gain_spread=SESSION_GAIN_SPREAD, noise_corner_hz=None,
                 bursts_per_min=0.0, burst_uv=None, reaction_ms=0.0, ramp_power=None, channel_names=None,
                 rest_level_log_sd=0.0, rest_jitter_log_sd=0.0, rest_settle_log_sd=0.0, pre_log=None,
                 drift_level_mean_per_s=0.0, drift_level_per_s=0.0, drift_channel_per_s=0.0):
        self.seed = seed
        self.name = name if name is not None else str(seed)
        # repetition-to-repetition and within-hold variation
        self.effort_log_sd = effort_log_sd        # lognormal effort; None: uniform rep_force_range
        self.rep_force_range = tuple(rep_force_range)
        self.jitter_log_sd = float(jitter_log_sd)  # per muscle per repetition
        self.rest_level_log_sd = float(rest_level_log_sd)    # total rest RMS per rest repetition, all channels ...
        self.rest_jitter_log_sd = float(rest_jitter_log_sd)  # ... and per channel (people relax differently each time)
        self.rest_settle_log_sd = float(rest_settle_log_sd)  # ... and per channel in a session's first REST_SETTLE_S
        # [G, C] log factor on the rest between a prompt and the movement (preparing gesture g); None: none
        self.pre_log = None if pre_log is None else np.asarray(pre_log, dtype=float)
        # slow drift within a hold: log activation rate per second, common (mean, sd) and per channel (sd)
        self.drift_level_mean_per_s = float(drift_level_mean_per_s)
        self.drift_level_per_s = float(drift_level_per_s)
        self.drift_channel_per_s = float(drift_channel_per_s)
        self.fluct_cv = float(fluct_cv)            # force fluctuation, CV ...
        self.fluct_common = float(fluct_common)    # share of the fluctuation common to all muscles
        self.fluct_hz = tuple(fluct_hz) if fluct_hz is not None else None   # ... band (None: 0.3-3 Hz)
        self.ramp_log_sd = float(ramp_log_sd)      # ramp duration per repetition
        self.overshoot = float(overshoot)          # onset overshoot, x the rise
        self.cocontraction = float(cocontraction)  # x max(old, new) while changing gesture
        self.session_gain_spread = float(session_gain_spread)
        self.noise_corner_hz = noise_corner_hz     # None: white noise floor
        self.ramp_power = ramp_power               # None: raised-cosine ramps; p: 1 - (1 - r)^p
        self.reaction_ms = float(reaction_ms)      # after a prompt (SimEMG(prompted=True)), ms
        self.bursts_per_min = float(bursts_per_min)  # short bursts (twitch, artefact), any gesture
        self.burst_uv = None if burst_uv is None else np.asarray(burst_uv, dtype=float)  # [C] RMS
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
        c = self.crosstalk.shape[0]
        if channel_names is None:
            channel_names = self.muscles if len(self.muscles) == c else tuple("ch%d" % i for i in range(c))
        self.channel_names = tuple(channel_names)             # [C] electrode names
        g, m = self.patterns.shape
        if g != len(self.class_names) or m != len(self.muscles):
            raise ValueError("patterns must be [%d gestures, %d muscles], got %s"
                             % (len(self.class_names), len(self.muscles), self.patterns.shape))

    _ARRAYS = ("patterns", "crosstalk", "channel_gain", "mvc_uv", "fl_hz", "fh_hz", "noise_uv",
               "mains_uv", "offset_uv", "wander_uv", "artifact_uv")

    def replace(self, **changes):
        """A copy with some attributes replaced (arrays copied)."""
        new = object.__new__(Subject)
        new.__dict__.update({k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in self.__dict__.items()})
        for k, v in changes.items():
            if k not in new.__dict__:
                raise AttributeError("Subject has no attribute %r" % k)
            setattr(new, k, np.asarray(v, dtype=float) if k in self._ARRAYS else v)
        return new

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

    def closest_gestures(self):
        """Smallest distance between two gestures' log channel RMS (rest
        included; noise floor counted), as `measure_3dc` would see it."""
        floor2 = self.noise_uv ** 2 + self.mains_uv ** 2 / 2
        lg = 0.5 * np.log(self.channel_rms_uv() ** 2 + floor2[None, :])
        return min(float(np.linalg.norm(lg[i] - lg[j]))
                   for i in range(len(lg)) for j in range(i + 1, len(lg)))

    @classmethod
    def from_seed(cls, seed=DEFAULT_SUBJECT):
        """Calibrated subject `seed` (int >= 0), drawn from the 3DC population:
        log(channel RMS / rest RMS) = 3DC mean pattern + a subject level
        (between-participant sd) + per-entry residuals (their sd); rest RMS,
        noise, mains share, spectrum, ramps and variation within the measured
        ranges. Draws with a class's RMS ratio outside the 3DC range (with
        CAL_RATIO_MARGIN) or two gestures closer than CAL_MIN_DISTANCE are
        redrawn from the same seeded stream."""
        _check_seed(seed)
        rng = np.random.default_rng(np.random.SeedSequence([0xCA1B, int(seed)]))
        mean = np.array(M["pattern_log_mean"]) + np.array(CAL_RATIO_LOG_SHIFT)[:, None]   # [4 active, 3 channels]
        resid = np.array(M["pattern_resid_log_sd"])
        g, c = mean.shape[0] + 1, mean.shape[1]
        # the subject level (how far gestures stand above rest, all alike) follows a
        # low-discrepancy sequence over seeds, so any run of seeds spans the
        # measured spread evenly (easy and hard subjects); the rest is random
        u = (0.5 + seed * 0.6180339887498949) % 1.0
        z = np.clip(np.log(u / (1.0 - u)) / 1.702, *CAL_LEVEL_CLIP)   # ~ normal quantile
        for _ in range(MAX_DRAWS):
            level = z * M["pattern_level_sd"]
            lr = mean + level + np.clip(rng.normal(size=mean.shape), -CAL_RESID_CLIP, CAL_RESID_CLIP) * resid
            rest_uv = CAL_REST_UV * np.exp(rng.normal(0.0, M["rest_channel_log_sd"], c))
            mains_frac = rng.uniform(M["mains_frac"]["min"], M["mains_frac"]["max"])
            noise_uv = np.sqrt(CAL_NOISE_FRAC) * rest_uv
            mains_uv = np.sqrt(2.0 * mains_frac) * rest_uv          # amplitude (peak)
            tonic = np.sqrt(np.maximum(1.0 - CAL_NOISE_FRAC - mains_frac, 0.05)) * rest_uv
            active = rest_uv[None, :] * np.exp(lr)                  # [4, C] total RMS
            floor2 = noise_uv ** 2 + mains_uv ** 2 / 2
            act_emg = np.sqrt(np.maximum(active ** 2 - floor2[None, :], (0.3 * rest_uv[None, :]) ** 2))
            pat = np.vstack([tonic[None, :], act_emg]) / CAL_MVC_UV
            k = np.exp(rng.uniform(*np.log(CAL_SPECTRUM_SCALE)))
            # the crosstalk is in the measured patterns; a small residual mix stays
            xt = rng.uniform(0.0, 0.08, (c, c))
            np.fill_diagonal(xt, 1.0)
            # two sources under each electrode with a lower and a higher spectrum;
            # each gesture mixes them in its own proportion, so a channel's
            # spectrum differs between gestures as in 3DC (median frequency per
            # channel varies across gestures with a log sd of about 0.15)
            w = np.clip(0.5 + rng.normal(0.0, CAL_SPECTRAL_MIX_SD, (g, c)), 0.0, 1.0)
            pat = np.clip(pat, 0.0, 0.95)
            pat2 = np.empty((g, 2 * c))
            pat2[:, 0::2], pat2[:, 1::2] = pat * np.sqrt(1.0 - w), pat * np.sqrt(w)
            xt2 = np.repeat(xt, 2, axis=1)
            base_fl = np.full(c, CAL_FL_HZ * k) * np.exp(rng.normal(0, 0.05, c))
            base_fh = np.full(c, CAL_FH_HZ * k) * np.exp(rng.normal(0, 0.05, c))
            split = np.tile([-CAL_SPECTRAL_SPLIT, CAL_SPECTRAL_SPLIT], c)
            subj = cls(
                int(seed), pat2, xt2, muscles=tuple("%s_%s" % (n, b) for n in MUSCLES for b in ("lo", "hi")),
                channel_names=MUSCLES,
                channel_gain=np.ones(c), mvc_uv=np.full(2 * c, CAL_MVC_UV),
                fl_hz=np.repeat(base_fl, 2) * np.exp(split), fh_hz=np.repeat(base_fh, 2) * np.exp(split),
                ramp_on_ms=rng.uniform(*CAL_RAMP_ON_MS), ramp_off_ms=rng.uniform(*CAL_RAMP_OFF_MS),
                noise_uv=noise_uv, mains_uv=mains_uv,
                offset_uv=rng.uniform(*OFFSET_UV_RANGE, c), wander_uv=rng.uniform(*CAL_WANDER_UV, c),
                artifact_uv=rng.uniform(*ARTIFACT_UV_RANGE, c),
                effort_log_sd=CAL_VARIATION_X * rng.uniform(M["effort_log_sd"]["min"], M["effort_log_sd"]["max"]),
                jitter_log_sd=CAL_VARIATION_X * rng.uniform(M["jitter_log_sd"]["min"], M["jitter_log_sd"]["max"]),
                fluct_cv=rng.uniform(*CAL_FLUCT_CV), fluct_hz=CAL_FLUCT_HZ, fluct_common=CAL_FLUCT_COMMON, ramp_log_sd=CAL_RAMP_LOG_SD,
                overshoot=rng.uniform(*CAL_OVERSHOOT), cocontraction=rng.uniform(*CAL_COCONTRACTION),
                noise_corner_hz=CAL_NOISE_CORNER_HZ, reaction_ms=rng.uniform(*CAL_REACTION_MS),
                ramp_power=CAL_RAMP_POWER,
                bursts_per_min=(np.exp(rng.uniform(*np.log(CAL_BURSTS_PER_MIN)))
                                if rng.uniform() < CAL_BURST_SHARE else 0.0),
                burst_uv=rest_uv * rng.uniform(*CAL_BURST_X) * np.exp(rng.normal(0, 0.3, c)))
            ratio = np.exp(lr).mean(axis=1)                # per class, as measure_3dc reports it
            if (np.all(ratio >= CAL_RATIO_MARGIN[0] * np.array(M["rms_ratio_min"]))
                    and np.all(ratio <= CAL_RATIO_MARGIN[1] * np.array(M["rms_ratio_max"]))
                    and g == len(CLASS_NAMES) and subj.closest_gestures() >= CAL_MIN_DISTANCE):
                return subj._with_rest_and_hold_draws(seed)
        raise RuntimeError("subject %d: no draw within the measured range in %d tries" % (seed, MAX_DRAWS))

    def _with_rest_and_hold_draws(self, seed):
        """Rest from one rest repetition to the next: the log sd of the total
        rest RMS between repetitions, common to all channels
        (`rest_level_log_sd`) and per channel around it
        (`rest_jitter_log_sd`), drawn in the 3DC range (triangular over min,
        median, max) from its own seeded stream (the other draws stay as they
        were), and how far off the rest is while the arm settles at the start
        of a session (`rest_first_log_dev`: the first rest of a 3DC block
        against the block's others). `SimEMG` scales the tone and the
        electrode noise of each rest repetition (dry contacts resettle).
        Also how the rest changes between a prompt and the movement while the
        subject prepares gesture g (`pre_log` [G, C], N(0, sd) with sd drawn
        from 3DC's `pre_log_dev` x CAL_PRE_X, the same each time: the first 100 ms of
        elicitations that have not started moving), and the slow drift within
        a hold (`hold_drift_level_log_mean`, `_sd`, `hold_drift_pattern_log`)."""
        rng = np.random.default_rng(np.random.SeedSequence([0xCA1B, int(seed), 1]))
        lv, jt = M["rest_rep_level_log_sd"], M["rest_rep_jitter_log_sd"]
        fd = M["rest_first_log_dev"]
        self.rest_level_log_sd = _draw_within(rng, lv)
        self.rest_jitter_log_sd = CAL_REST_JITTER_X * _draw_within(rng, jt)
        first = _draw_within(rng, fd)
        # measured against the other rests, which vary by themselves too
        self.rest_settle_log_sd = float(np.sqrt(max(first ** 2 - self.rest_level_log_sd ** 2
                                                    - self.rest_jitter_log_sd ** 2, 0.0)))
        pd = M["pre_log_dev"]
        g, c = len(self.class_names), self.channels
        sd = CAL_PRE_X * _draw_within(rng, pd)
        self.pre_log = rng.normal(0.0, sd, (g, c))
        self.pre_log[config.REST] = 0.0
        # drift within a hold: the measured late-minus-early mean and spread, less what
        # the ramps and fluctuation alone give (CAL_DRIFT_BASE), per unit of drift
        # between the two parts
        mean = _draw_within(rng, M["hold_drift_level_log_mean"])
        lev = _draw_within(rng, M["hold_drift_level_log_sd"])
        pat = _draw_within(rng, M["hold_drift_pattern_log"])
        b_lev, b_pat = CAL_DRIFT_BASE
        a, b, c = CAL_DRIFT_MEAN_BASE
        b_mean = a + b * self.ramp_on_ms * 1e-3 + c * self.overshoot
        self.drift_level_mean_per_s = (mean - b_mean) / CAL_DRIFT_GAIN_S
        self.drift_level_per_s = float(np.sqrt(max(lev ** 2 - b_lev ** 2, 0.0)) / CAL_DRIFT_GAIN_S)
        # RMS over 3 channels of deviations from their mean = sd x sqrt(2/3)
        self.drift_channel_per_s = float(np.sqrt(max(pat ** 2 - b_pat ** 2, 0.0)) / CAL_DRIFT_PATTERN_GAIN_S
                                         / np.sqrt(2.0 / 3.0))
        return self

    def main_channel(self):
        """[M] the electrode that sees each muscle most."""
        return np.argmax(self.crosstalk, axis=0)

    def easy(self):
        """This subject's anatomy (patterns, electrodes, spectrum, noise) with
        clean, steady contractions: fast ramps, little effort variation or
        fluctuation, no overshoot or co-contraction, electrodes re-donned
        exactly. The shipped weights classify it almost perfectly."""
        return self.replace(name=EASY if self.seed == DEFAULT_SUBJECT else "easy%d" % self.seed,
                            effort_log_sd=0.03, jitter_log_sd=0.02, fluct_cv=0.04, fluct_hz=None, ramp_log_sd=0.0,
                            overshoot=0.0, cocontraction=0.0, ramp_on_ms=80.0, ramp_off_ms=90.0,
                            bursts_per_min=0.0, reaction_ms=0.0, ramp_power=None,
                            session_gain_spread=0.02, rest_level_log_sd=0.0, rest_jitter_log_sd=0.0,
                            rest_settle_log_sd=0.0, pre_log=None, drift_level_mean_per_s=0.0,
                            drift_level_per_s=0.0, drift_channel_per_s=0.0)

    @classmethod
    def legacy(cls, seed=DEFAULT_SUBJECT):
        """The muscle-model population, not calibrated to 3DC (100 % separable):
        draws whose gestures are not distinguishable (see `separation`) are
        rejected and redrawn from the same seeded stream."""
        _check_seed(seed)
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
                return subj.replace(name="legacy%d" % seed)
        raise RuntimeError("subject %d: no distinguishable draw in %d tries" % (seed, MAX_DRAWS))

    def describe(self):
        lines = ["subject %s: ramps on %.0f ms / off %.0f ms" % (self.name, self.ramp_on_ms, self.ramp_off_ms)]
        rms = self.channel_rms_uv()
        for gi, name in enumerate(self.class_names):
            lines.append("  %-10s activation %s  channel RMS %s uV" % (
                name, np.array2string(self.patterns[gi], precision=2),
                np.array2string(rms[gi], precision=0)))
        return "\n".join(lines)


def _draw_within(rng, stat):
    """One subject's value of a measured 3DC statistic ({"min", "median",
    "max"}): triangular around the median over CAL_REST_SPAN of the spread on
    each side (12 simulated subjects measured with 3DC's few segments each
    must land inside the 12 participants' range)."""
    m = stat["median"]
    return float(rng.triangular(m - CAL_REST_SPAN * (m - stat["min"]), m, m + CAL_REST_SPAN * (stat["max"] - m)))


def _check_seed(seed):
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError("subject seed must be an integer >= 0, got %r" % (seed,))


def named(spec):
    """Subject from a command-line name: N (calibrated seed), "easy" (the
    default subject, clean contractions), "easyN", or "legacyN"."""
    if isinstance(spec, Subject):
        return spec
    if isinstance(spec, (int, np.integer)) and not isinstance(spec, bool):
        return Subject.from_seed(int(spec))
    text = str(spec).strip().lower()
    for prefix, make in (("easy", lambda n: Subject.from_seed(n).easy()), ("legacy", Subject.legacy)):
        if text.startswith(prefix):
            rest = text[len(prefix):]
            if rest == "" and prefix == "easy":
                return make(DEFAULT_SUBJECT)
            if rest.isdigit():
                return make(int(rest))
    if text.isdigit():
        return Subject.from_seed(int(text))
    raise ValueError("unknown subject %r (an integer seed, easy, easyN or legacyN)" % (spec,))
