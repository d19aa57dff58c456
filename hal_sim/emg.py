"""Simulated surface EMG as the board's ADC delivers it (numpy, vectorised).

Physiological model (per muscle j, Gaussian band-limited stochastic sEMG):
  e_j(t) = MVC_j * a_j(t) * (1 + f_j(t)) * s_j(t)                         [uV]
  s_j    unit-variance Gaussian noise shaped by an FIR whose power spectrum is
         the Shwedyk et al. (1977) surface-EMG model
         P(f) ~ fh^4 f^2 / ((f^2 + fl^2) (f^2 + fh^2)^2)
         (subject-specific fl 45-70 Hz, fh 110-160 Hz: peak 57-83 Hz, median
         frequency 85-121 Hz, 99 % of the power in 20-450 Hz) times the front end's
         20 Hz (2nd-order) high-pass and 450 Hz (4th-order) low-pass;
  a_j    activation (fraction of MVC) of the current gesture; at every gesture
         change it moves from its value then to the new target along a raised
         cosine lasting the subject's onset/offset ramp; the target is the
         subject's pattern times this repetition's effort (0.6-1.4) and a
         per-muscle jitter (lognormal, sigma 0.15);
  f_j    slow force fluctuation (sum of 4 sinusoids, 0.3-3 Hz, CV 10 %).
Electrode i sees  v_i = sum_j X_ij e_j + n_i + mains_i + wander_i + offset_i
  + artefact_i, with crosstalk X (diagonal 1, off-diagonal 0.05-0.45, times a
  per-electrode gain), white amplifier/electrode noise n, residual 50 Hz
  (+ 20 % third harmonic) after the notch, 0.1-0.6 Hz baseline wander, the
  DC offset left after AC coupling, and a 2-6 Hz damped motion artefact at
  each gesture change. Rest differs from one rest repetition to the next:
  each channel's tone and electrode noise scale by a lognormal factor (level
  common to all channels and per-channel jitter; in a session's first
  REST_SETTLE_S also by a per-session settling offset), the subject's
  `rest_*_log_sd`, measured on 3DC by benchmarks/measure_3dc.py; between
  a prompt (perceived after PRE_DELAY_MS, at once when the gesture was
  shown ahead: `preview`, as in recording sessions) and the movement it
  takes the gesture's pre-state (`pre_log`,
  the same each time for that gesture: the subject prepares it). A hold
  drifts slowly: effort eases off and the pattern wanders (log activation
  rate per second drawn per repetition, common and per channel, saturating
  after DRIFT_TAU_S). Each
  session (seed) also scales every electrode's gain by a lognormal factor
  (sigma 0.10: the electrodes never sit exactly where they sat when the
  training data were recorded).

Front end and ADC (the board): AD620 instrumentation amplifier G = 100 (as in
the paper), second stage G = 10, total `GAIN` = 1000 V/V by default; the
second stage's gain is a jumper set at fitting to one of `GAIN_STEPS`
(`SimEMG(gain=...)`, `hal_sim.fitting` chooses it); output biased at mid
rail 1.65 V; 12-bit ADC at 3.3 V reference: counts = round(2048 + v * gain /
(3.3 V / 4096)), clipped to 0..4095 (amplifier saturation). One count is
`uv_per_count(gain)` microvolts at the electrodes (0.806 uV at 1000).

The output is a function of (subject, seed, gesture timeline) only: the
noise carriers are made in fixed chunks from their own seeded streams and the
ramps are functions of the time since the last transition, so how `read()`
is called (block sizes) never changes a sample.
"""

import numpy as np

from device import config
from hal_sim import subjects

ADC_BITS = 12
VREF_V = 3.3
ADC_MID = 2048                   # mid-rail bias, counts
ADC_MIN = 0
ADC_MAX = (1 << ADC_BITS) - 1
GAIN = 1000                      # the paper's front-end voltage gain (AD620 x100, then x10), V/V
# The board's gain steps (V/V): the second stage (after the AC coupling) takes
# x2.5, x5, x10 or x20 by a jumper while the AD620 stays at x100 (a dry
# electrode's DC offset, up to a few hundred mV, would saturate it above
# that). Octave steps (6 dB) place a fitted subject's strongest contraction
# between half and all of the fitting headroom whoever wears it; the four
# span the 3DC-calibrated population (DEFAULT_SUBJECTS' strongest and weakest
# channels differ 4x at 1000). Below 250 rest falls to a few counts (the
# device's flat-channel check, hand_config.FLAT_MAD_Q4, sits at 0.5); above
# 2000 a DC offset of 40 uV is already 100 counts off mid-rail.
GAIN_STEPS = (250, 500, 1000, 2000)

HP_HZ = 20.0                     # front-end high-pass corner (2nd order)
LP_HZ = 450.0                    # anti-alias low-pass corner (4th order)
FIR_TAPS = 255                   # spectral shaping filter length (samples)
CHUNK = 4096                     # samples per pre-generated noise chunk
MAINS_HZ = 50.0
MAINS_DRIFT = 0.001              # relative mains-frequency offset, +/-
MAINS_H3 = 0.2                   # third-harmonic amplitude relative to the fundamental
FLUCT_TERMS = 4
FLUCT_HZ = (0.3, 3.0)
WANDER_TERMS = 2
WANDER_HZ = (0.1, 0.6)
ARTIFACT_HZ = (2.0, 6.0)
ARTIFACT_TAU_S = 0.12
LOOKAHEAD = 1024                 # samples generated ahead (never past a scripted change)
SESSION_GAIN_SPREAD = subjects.SESSION_GAIN_SPREAD   # default lognormal sigma per session (re-donning)
REACTION_LOG_SD = 0.25           # reaction time per prompt (lognormal sigma)
EXTRA_TAU_FRAC = 0.5             # overshoot / co-contraction bump: peaks at this x the ramp, then decays
EXTRA_SETTLE = 16.0             # ... and is taken as over after this many time constants
DRIFT_TAU_S = 3.0                # drift within a hold: log activation rate x tau (1 - exp(-t / tau))
DRIFT_REF_S = 2.5                # ... the pattern (a steady median) is met this long into the movement
PRE_DELAY_MS = 100.0             # a prompt is perceived this long after it is given (the pre-state starts)
REST_SETTLE_S = 8.0              # rest starting this early in a session is off by the settling offset


def emg_psd(f, fl, fh):
    """Shwedyk surface-EMG power spectrum shape (unnormalised) at `f` Hz."""
    f2 = np.asarray(f, dtype=float) ** 2
    return fh ** 4 * f2 / ((f2 + fl ** 2) * (f2 + fh ** 2) ** 2)


def drift_progress(t_s):
    """Share of a hold's drift reached `t_s` seconds into the movement:
    1 - exp(-t / DRIFT_TAU_S)."""
    return 1.0 - np.exp(-np.asarray(t_s, dtype=float) / DRIFT_TAU_S)


def front_end_power(f):
    """|H(f)|^2 of the front end's band-pass (20 Hz HP x2, 450 Hz LP x4 Butterworth)."""
    f = np.asarray(f, dtype=float)
    hp = (f / HP_HZ) ** 4 / (1.0 + (f / HP_HZ) ** 4)
    lp = 1.0 / (1.0 + (f / LP_HZ) ** 8)
    return hp * lp


def shaping_fir(fs, fl, fh, taps=FIR_TAPS):
    """Linear-phase FIR (taps,) whose output for unit white noise has unit
    variance and power spectrum emg_psd * front_end_power."""
    nfft = 8192
    f = np.fft.rfftfreq(nfft, 1.0 / fs)
    mag = np.sqrt(emg_psd(f, fl, fh) * front_end_power(f))
    h = np.roll(np.fft.irfft(mag, nfft), taps // 2)[:taps] * np.hanning(taps + 2)[1:-1]
    return h / np.sqrt(np.sum(h ** 2))


def counts_per_uv(gain=GAIN):
    """ADC counts per electrode microvolt at front-end `gain` (V/V)."""
    return gain * 1e-6 / (VREF_V / (1 << ADC_BITS))


def uv_per_count(gain=GAIN):
    """Electrode microvolts per ADC count at front-end `gain` (V/V)."""
    return 1.0 / counts_per_uv(gain)


def check_gain(gain):
    """`gain` as an int if it is one of GAIN_STEPS, else ValueError naming them."""
    if isinstance(gain, bool) or gain not in GAIN_STEPS:
        raise ValueError("front-end gain %r is not one of the board's steps %s"
                         % (gain, ", ".join(map(str, GAIN_STEPS))))
    return int(gain)


def to_counts(uv, gain=GAIN):
    """Electrode microvolts -> ADC counts (int32), as the board's front end at
    `gain` (V/V) + ADC."""
    return np.clip(np.rint(ADC_MID + np.asarray(uv) * counts_per_uv(gain)), ADC_MIN, ADC_MAX).astype(np.int32)


class _Chunked:
    """Rows of a signal made CHUNK samples at a time by `_make(k)` (in order
    k = 0, 1, ...); `get(start, n)` returns [rows, n] for samples
    start..start+n-1. Access moves forward: chunks wholly before `start` are
    dropped."""

    def __init__(self):
        self._chunks = []      # [(k, array [rows, CHUNK])] in order
        self._next = 0

    def get(self, start, n):
        end = start + n
        while self._next * CHUNK < end:
            self._chunks.append((self._next, self._make(self._next)))
            self._next += 1
        while self._chunks and (self._chunks[0][0] + 1) * CHUNK <= start:
            self._chunks.pop(0)
        if not self._chunks or self._chunks[0][0] * CHUNK > start:
            raise ValueError("EMG stream read backwards (sample %d already dropped)" % start)
        k0 = self._chunks[0][0]
        if end <= (k0 + 1) * CHUNK:
            a = start - k0 * CHUNK
            return self._chunks[0][1][:, a:a + n]
        whole = np.concatenate([c for _, c in self._chunks], axis=1)
        a = start - k0 * CHUNK
        return whole[:, a:a + n]


def _sines(rng, rows, terms, hz, amp):
    """(freq [rows, terms], phase, amplitude) of random slow sinusoids."""
    return (rng.uniform(hz[0], hz[1], (rows, terms)), rng.uniform(0, 2 * np.pi, (rows, terms)),
            np.broadcast_to(np.asarray(amp, dtype=float).reshape(-1, 1), (rows, terms)) * np.sqrt(2.0 / terms))


SLOW_STEP = 32                   # slow modulations (< 3 Hz) are evaluated every 32 samples


def _eval_sines(params, t):
    """Sum of the slow sinusoids at times t (s, evenly spaced), evaluated
    every SLOW_STEP samples and linearly interpolated (error < 1e-4 of the
    amplitude below 3 Hz)."""
    f, ph, a = params
    n = len(t)
    dt = t[1] - t[0]
    idx = np.arange(0, n + SLOW_STEP, SLOW_STEP)
    tc = t[0] + idx * dt
    coarse = np.einsum("rk,rkn->rn", a, np.sin(2 * np.pi * f[:, :, None] * tc[None, None, :] + ph[:, :, None]))
    pos = np.arange(n)
    return np.array([np.interp(pos, idx, row) for row in coarse])


class MuscleCarriers(_Chunked):
    """[M, n] unit-variance shaped noise of each muscle times (1 + fluctuation)."""

    def __init__(self, subject, fs, seed):
        super().__init__()
        self.fs = fs
        rng = np.random.default_rng(np.random.SeedSequence([0xE36C, subject.seed, seed, 0]))
        self._white = rng
        m = len(subject.muscles)
        self._fir = [shaping_fir(fs, subject.fl_hz[j], subject.fh_hz[j]) for j in range(m)]
        nfft = 1
        while nfft < CHUNK + FIR_TAPS - 1:
            nfft *= 2
        self._nfft = nfft
        self._H = np.array([np.fft.rfft(h, nfft) for h in self._fir])
        self._tail = rng.standard_normal((m, FIR_TAPS - 1))
        # fluctuation: a drive common to all muscles (share `fluct_common` of
        # the variance, as when the effort wavers) plus each muscle's own
        self._common = float(subject.fluct_common)
        rows = m + 1 if self._common > 0 else m
        self._fluct = _sines(rng, rows, FLUCT_TERMS, subject.fluct_hz or FLUCT_HZ, np.full(rows, subject.fluct_cv))

    def _make(self, k):
        m = self._H.shape[0]
        w = np.concatenate((self._tail, self._white.standard_normal((m, CHUNK))), axis=1)
        self._tail = w[:, -(FIR_TAPS - 1):]
        y = np.fft.irfft(np.fft.rfft(w, self._nfft, axis=1) * self._H, self._nfft, axis=1)
        y = y[:, FIR_TAPS - 1:FIR_TAPS - 1 + CHUNK]
        t = (k * CHUNK + np.arange(CHUNK)) / self.fs
        f = _eval_sines(self._fluct, t)
        if self._common > 0:
            f = np.sqrt(self._common) * f[-1:] + np.sqrt(1.0 - self._common) * f[:-1]
        return y * (1.0 + f)


BURST_S = (0.15, 0.35)           # duration of a burst (Hann envelope), s


class Background(_Chunked):
    """[2C, n] microvolts of everything that is not muscle: rows 0..C-1 the
    electrode/amplifier noise (white, or low-passed at the subject's
    `noise_corner_hz`; `SimEMG` scales it per rest repetition), rows C..2C-1
    mains, baseline wander, DC offset and short bursts (twitches/artefacts,
    Poisson at the subject's `bursts_per_min`, EMG-shaped)."""

    def __init__(self, subject, fs, seed):
        super().__init__()
        self.fs = fs
        rng = np.random.default_rng(np.random.SeedSequence([0xE36C, subject.seed, seed, 1]))
        self._rng = rng
        c = subject.channels
        self._noise = subject.noise_uv[:, None]
        self._offset = subject.offset_uv[:, None]
        self._mains_hz = MAINS_HZ * (1.0 + rng.uniform(-MAINS_DRIFT, MAINS_DRIFT))
        self._mains_amp = subject.mains_uv[:, None]
        self._mains_ph = rng.uniform(0, 2 * np.pi, (c, 1))
        self._h3_ph = rng.uniform(0, 2 * np.pi, (c, 1))
        self._wander = _sines(rng, c, WANDER_TERMS, WANDER_HZ, subject.wander_uv)
        self._noise_fir = None
        if subject.noise_corner_hz:
            nfft = 8192
            f = np.fft.rfftfreq(nfft, 1.0 / fs)
            mag = np.sqrt(front_end_power(f) / (1.0 + (f / subject.noise_corner_hz) ** 2))
            h = np.roll(np.fft.irfft(mag, nfft), FIR_TAPS // 2)[:FIR_TAPS] * np.hanning(FIR_TAPS + 2)[1:-1]
            self._noise_fir = h / np.sqrt(np.sum(h ** 2))
        self._burst_rate = subject.bursts_per_min / 60.0 / fs      # per sample
        if self._burst_rate > 0:
            self._burst_uv = subject.burst_uv[:, None]
            self._burst_fir = shaping_fir(fs, subject.fl_hz[0], subject.fh_hz[0])
            self._burst_rng = np.random.default_rng(np.random.SeedSequence([0xE36C, subject.seed, seed, 3]))

    def _make(self, k):
        c = self._noise.shape[0]
        t = (k * CHUNK + np.arange(CHUNK)) / self.fs
        w = 2 * np.pi * self._mains_hz * t
        sa, ca = np.sin(w), np.cos(w)
        s3, c3 = sa * (3.0 - 4.0 * sa * sa), ca * (4.0 * ca * ca - 3.0)   # sin 3w, cos 3w
        # sin(w + p) = sin w cos p + cos w sin p, per channel phase p
        mains = self._mains_amp * (sa[None, :] * np.cos(self._mains_ph) + ca[None, :] * np.sin(self._mains_ph)
                                   + MAINS_H3 * (s3[None, :] * np.cos(self._h3_ph)
                                                 + c3[None, :] * np.sin(self._h3_ph)))
        w = self._rng.standard_normal((c, CHUNK + (FIR_TAPS - 1 if self._noise_fir is not None else 0)))
        if self._noise_fir is not None:
            w = np.array([np.convolve(row, self._noise_fir, mode="valid") for row in w])
        out = self._offset + mains + _eval_sines(self._wander, t)
        if self._burst_rate > 0:
            br = self._burst_rng
            for _ in range(br.poisson(self._burst_rate * CHUNK)):
                a = int(br.integers(0, CHUNK))
                n = int(br.uniform(*BURST_S) * self.fs)
                env = np.hanning(n + 2)[1:-1] * np.sqrt(8.0 / 3.0)      # unit-RMS envelope
                car = np.convolve(br.standard_normal(n + FIR_TAPS - 1), self._burst_fir, mode="valid")
                k = min(n, CHUNK - a)
                out[:, a:a + k] += self._burst_uv * (env * car)[None, :k]
        return np.vstack((self._noise * w, out))


class SimEMG:
    """EMG source following a gesture timeline: a `Scenario`, or a gesture set
    with `set_gesture` (which overrides the scenario from the current sample
    until `set_gesture(None)`). `read(n)` -> int32 [n, C] ADC counts.
    `gain`: the board's front-end gain (V/V, one of GAIN_STEPS); `effort`:
    every gesture repetition's effort (x pattern) instead of the subject's
    draw (a fitting session's strongest contraction, `hal_sim.fitting`), or
    a sequence of efforts, one per elicitation in turn (cycling): gestures at
    several known force levels (proportional speed, `tests/test_speed.py`)."""

    adc_min = ADC_MIN
    adc_max = ADC_MAX
    adc_bits = ADC_BITS

    def __init__(self, subject, scenario=None, seed=1, fs=config.FS_HZ, donning=None, prompted=False,
                 preview=False, gain=GAIN, effort=None):
        self.gain = check_gain(gain)
        # a sequence: the force level of each elicitation in turn (cycling)
        self.efforts = tuple(float(e) for e in effort) if isinstance(effort, (tuple, list)) else None
        self.effort = None if effort is None or self.efforts else float(effort)
        for e in self.efforts or (() if self.effort is None else (self.effort,)):
            if not e > 0:
                raise ValueError("effort must be > 0 (x the pattern), got %r" % (effort,))
        self._elicitations = 0
        self.subject = subject
        self.scenario = scenario
        self.fs = int(fs)
        self.seed = int(seed)
        self.prompted = bool(prompted)   # scripted changes are prompts: the subject reacts after reaction_ms
        self.preview = bool(preview)     # ... and knew the gesture ahead (a recording's "next: X"): prepared at once
        self.channels = subject.channels
        self.channel_names = tuple(subject.channel_names)
        self.class_names = subject.class_names
        self._carriers = MuscleCarriers(subject, self.fs, self.seed)
        self._background = Background(subject, self.fs, self.seed)
        self._events = np.random.default_rng(np.random.SeedSequence([0xE36C, subject.seed, self.seed, 2]))
        self._rest_rng = np.random.default_rng(np.random.SeedSequence([0xE36C, subject.seed, self.seed, 5]))
        self._drift_rng = np.random.default_rng(np.random.SeedSequence([0xE36C, subject.seed, self.seed, 6]))
        self._settle = self._rest_rng.normal(0.0, subject.rest_settle_log_sd, self.channels)
        self._main_channel = subject.main_channel()
        # electrode gains of this donning (a session seed; `donning` = another
        # session's seed keeps that session's electrode placement)
        session_gain = np.exp(self._events.normal(0.0, subject.session_gain_spread, self.channels))
        if donning is not None:
            don = np.random.default_rng(np.random.SeedSequence([0xE36C, subject.seed, int(donning), 2]))
            session_gain = np.exp(don.normal(0.0, subject.session_gain_spread, self.channels))
        self._mix = subject.mixing_uv() * session_gain[:, None]
        self._rep_force = subject.rep_force_range
        self._rep_effort_sd = subject.effort_log_sd
        self._rep_jitter = subject.jitter_log_sd
        self._ramp_on = max(1, int(round(subject.ramp_on_ms * 1e-3 * self.fs)))
        self._ramp_off = max(1, int(round(subject.ramp_off_ms * 1e-3 * self.fs)))
        self.t = 0                               # next sample index
        self._override = None
        g0 = scenario.gesture_at(0) if scenario is not None else config.REST
        rv = self._rest_variation(g0)
        self._noise_k = np.ones(self.channels) if rv is None else rv
        tgt = subject.patterns[g0] * (1.0 if rv is None else rv[self._main_channel])
        self.gesture = g0                        # class index being made now
        self.transitions = [(0, g0)]            # (sample, class index) of every change
        self._seg = self._segment(0, tgt, tgt, artifact=False)
        self._empty = np.zeros((0, self.channels), dtype=np.int32)
        self._drop_lookahead()

    # --- gesture timeline ---
    def set_gesture(self, name):
        """Make gesture `name` (class name or index) from now on; None returns to the scenario."""
        if name is None:
            self._override = None
            g = self.scenario.gesture_at(self.t) if self.scenario is not None else config.REST
        else:
            g = name if isinstance(name, (int, np.integer)) else self.subject.gesture_index(name)
            if not 0 <= g < len(self.class_names):
                raise ValueError("gesture index %r outside 0..%d" % (g, len(self.class_names) - 1))
            self._override = int(g)
        self._drop_lookahead()       # regenerated identically, minus any scripted change
        if g != self.gesture:
            self._transition(int(g))

    def _next_event(self):
        if self._override is not None or self.scenario is None:
            return None
        return self.scenario.next_boundary(self.t)

    def _segment(self, t_change, a0, target, artifact, scale=1.0, extra=None, delay=0):
        """Activation from a0 to target: a raised-cosine ramp starting `delay`
        samples after the change (reaction), plus the `extra` bump."""
        t0 = t_change + int(delay)
        rising = target > a0
        ramp = np.maximum(1.0, np.round(np.where(rising, self._ramp_on, self._ramp_off) * scale))
        seg = {"t0": t0, "t_change": t_change, "a0": a0, "d": target - a0, "ramp": ramp[:, None], "art": None,
               "settled_at": t0 + int(ramp.max()), "extra": None, "noise_k": self._noise_k,
               "before": None, "drift": None}
        if extra is not None and np.any(extra > 0):
            tau = max(1.0, EXTRA_TAU_FRAC * float(ramp.max()))
            seg["extra"] = (extra[:, None], tau)
            seg["settled_at"] = max(seg["settled_at"], t0 + int(EXTRA_SETTLE * tau))
        if artifact:
            c = self.channels
            ev = self._events
            amp = self.subject.artifact_uv * ev.uniform(0.3, 1.0, c) * ev.choice((-1.0, 1.0), c)
            seg["art"] = (amp[:, None], ev.uniform(*ARTIFACT_HZ, c)[:, None],
                          ev.uniform(0, 2 * np.pi, c)[:, None])
            seg["art_t0"] = t_change
            seg["art_until"] = t_change + int(6 * ARTIFACT_TAU_S * self.fs)
        return seg

    def _shape(self, r):
        """Ramp progress 0..1 at r = 0..1 (exactly 1 at r = 1): a raised cosine,
        or with the subject's `ramp_power` p a fast rise and slow settling,
        1 - (1 - r)^p."""
        p = self.subject.ramp_power
        if p is None:
            return 0.5 - 0.5 * np.cos(np.pi * r)
        return 1.0 - (1.0 - r) ** p

    @staticmethod
    def _bump(tt, tau):
        """(t / tau) exp(1 - t / tau): 0 at the change, 1 at tau, 0.41 at 3 tau."""
        u = np.maximum(tt, 0.0) / tau
        return u * np.exp(1.0 - u)

    def _activation_at(self, t):
        s = self._seg
        r = np.clip((t - s["t0"]) / s["ramp"][:, 0], 0.0, 1.0)
        a = s["a0"] + s["d"] * self._shape(r)
        if s["drift"] is not None and t > s["t0"]:
            a = a * np.exp(s["drift"] * drift_progress((t - s["t0"]) / self.fs))
        if s["before"] is not None and t - s["t_change"] < s["before"][0]:
            a = s["before"][1]
        if s["extra"] is not None and t < s["settled_at"]:
            amp, tau = s["extra"]
            a = a + amp[:, 0] * self._bump(float(t - s["t0"]), tau)
        return a

    def _transition(self, g):
        a_now = self._activation_at(self.t)
        pat = self.subject.patterns[g]
        ev = self._events
        jitter = np.exp(ev.normal(0.0, self._rep_jitter, len(pat)))
        if self._rep_effort_sd is None:
            effort = ev.uniform(*self._rep_force) if g != config.REST else 1.0
        else:
            effort = float(np.exp(ev.normal(0.0, self._rep_effort_sd))) if g != config.REST else 1.0
        if self.effort is not None and g != config.REST:
            effort = self.effort         # drawn all the same: the other draws do not move
        if self.efforts and g != config.REST:
            effort = self.efforts[self._elicitations % len(self.efforts)]
            self._elicitations += 1
        rv = self._rest_variation(g)
        if rv is not None:
            self._noise_k = rv
        target = pat * effort * jitter * (1.0 if rv is None else rv[self._main_channel])
        if g != config.REST and self.subject.drift_level_mean_per_s:
            # the subject's patterns are steady medians: a hold that eases off starts above them
            m = self.subject.drift_level_mean_per_s * DRIFT_TAU_S
            target = target * np.exp(-m * drift_progress(DRIFT_REF_S))
        subj = self.subject
        scale, extra, delay = 1.0, None, 0
        if self.prompted and subj.reaction_ms > 0:
            delay = int(round(subj.reaction_ms * 1e-3 * self.fs * np.exp(ev.normal(0.0, REACTION_LOG_SD))))
        if subj.ramp_log_sd > 0 or subj.overshoot > 0 or subj.cocontraction > 0:
            scale = float(np.exp(ev.normal(0.0, subj.ramp_log_sd)))
            extra = subj.overshoot * np.maximum(target - a_now, 0.0)
            if g != config.REST and self.gesture != config.REST:       # gesture to gesture
                extra = extra + subj.cocontraction * np.maximum(a_now, target)
        before = None
        pre_at = 0 if self.preview else int(round(PRE_DELAY_MS * 1e-3 * self.fs))
        if delay > pre_at and subj.pre_log is not None and g != config.REST and self.gesture == config.REST:
            # preparing the gesture: from the prompt (previewed) or PRE_DELAY_MS after it until
            # the movement starts, the rest takes gesture g's pre-state
            before = (pre_at, a_now, self._noise_k)
            pre = np.exp(subj.pre_log[g])
            self._noise_k = self._noise_k * pre
            a_now = a_now * pre[self._main_channel]
        self._seg = self._segment(self.t, a_now, target, artifact=True, scale=scale, extra=extra,
                                  delay=delay)
        self._seg["before"] = before
        if g != config.REST and (subj.drift_level_mean_per_s != 0 or subj.drift_level_per_s > 0
                                 or subj.drift_channel_per_s > 0):
            # effort eases off (or not) and the pattern wanders, each channel's muscles alike
            dr = self._drift_rng
            rate = (dr.normal(subj.drift_level_mean_per_s, subj.drift_level_per_s)
                    + dr.normal(0.0, subj.drift_channel_per_s, self.channels)[self._main_channel])
            self._seg["drift"] = rate * DRIFT_TAU_S       # log factor reached late in a long hold
        self.gesture = g
        self.transitions.append((self.t, g))

    def _rest_variation(self, g):
        """Rest repetition factors: F [C] on each channel's rest (tone and
        electrode noise alike; mains, wander and offset stay), None for a
        gesture or a subject without rest variation (the noise then keeps its
        last factor). F_c = exp(N(0, rest_level_log_sd) + N(0,
        rest_jitter_log_sd)), in a session's first REST_SETTLE_S also times
        exp(its settling offset, N(0, rest_settle_log_sd) per channel, drawn
        once per session: the arm has not settled yet). Drawn from their own
        stream, so the other draws do not move."""
        subj = self.subject
        if g != config.REST or not (subj.rest_level_log_sd > 0 or subj.rest_jitter_log_sd > 0
                                    or subj.rest_settle_log_sd > 0):
            return None
        r = self._rest_rng
        lf = r.normal(0.0, subj.rest_level_log_sd) + r.normal(0.0, subj.rest_jitter_log_sd, self.channels)
        if self.t < REST_SETTLE_S * self.fs:
            lf = lf + self._settle
        return np.exp(lf)

    def gesture_at(self, sample):
        """Class index of the gesture being made at `sample` (<= self.t)."""
        i = len(self.transitions) - 1
        while i > 0 and self.transitions[i][0] > sample:
            i -= 1
        return self.transitions[i][1]

    # --- samples ---
    def activation(self):
        """Current activation per muscle (fraction of MVC)."""
        return self._activation_at(self.t)

    def _emit(self, t0, n):
        """Samples t0..t0+n-1 of the current segment, int32 [n, C] (pure: the
        same whatever the block boundaries)."""
        s = self._seg
        car = self._carriers.get(t0, n)
        if t0 >= s["settled_at"]:
            act = (s["a0"] + s["d"])[:, None]
        else:
            tt = np.arange(t0, t0 + n) - s["t0"]
            r = np.clip(tt[None, :] / s["ramp"], 0.0, 1.0)
            act = s["a0"][:, None] + s["d"][:, None] * self._shape(r)
            if s["extra"] is not None:
                amp, tau = s["extra"]
                on = tt < s["settled_at"] - s["t0"]          # exactly 0 after: block size never matters
                act = act + amp * (self._bump(tt.astype(float), tau) * on)[None, :]
        if s["drift"] is not None and t0 + n > s["t0"]:
            tt = np.maximum(np.arange(t0, t0 + n) - s["t0"], 0).astype(float)
            act = act * np.exp(s["drift"][:, None] * drift_progress(tt / self.fs)[None, :])
        nk = np.broadcast_to(s["noise_k"][:, None], (self.channels, n))
        if s["before"] is not None and t0 - s["t_change"] < s["before"][0]:
            pre_at, a_before, nk_before = s["before"]
            early = (np.arange(t0, t0 + n) - s["t_change"]) < pre_at        # not yet preparing
            act = np.where(early[None, :], a_before[:, None], act)
            nk = np.where(early[None, :], nk_before[:, None], nk)
        e = act * car
        # explicit sum over muscles (not a BLAS matmul) so every sample is
        # computed the same way whatever the block length
        c = self.channels
        bg = self._background.get(t0, n)
        uv = bg[c:] + nk * bg[:c] + self._mix[:, 0:1] * e[0]
        for j in range(1, e.shape[0]):
            uv = uv + self._mix[:, j:j + 1] * e[j]
        if s["art"] is not None and t0 < s["art_until"]:
            amp, f, ph = s["art"]
            k = min(n, s["art_until"] - t0)
            dt = (np.arange(t0, t0 + k) - s["art_t0"]) / self.fs
            uv[:, :k] += amp * np.exp(-dt / ARTIFACT_TAU_S) * np.sin(2 * np.pi * f * dt + ph)
        return np.ascontiguousarray(to_counts(uv, self.gain).T)

    def _drop_lookahead(self):
        self._buf = self._empty
        self._pos = 0
        self._event_at = None

    def _refill(self):
        """Buffer is empty: make the transition due now, then generate up to
        LOOKAHEAD samples (never past the next scripted change)."""
        if self._event_at is not None and self.t == self._event_at:
            self._transition(self.scenario.gesture_at(self.t))  # new repetition even if the same gesture
        nxt = self._next_event()
        k = LOOKAHEAD if nxt is None else min(LOOKAHEAD, nxt - self.t)
        self._event_at = nxt if nxt is not None and self.t + k == nxt else None
        self._buf = self._emit(self.t, k)
        self._pos = 0

    def read(self, n):
        """The next `n` samples: int32 [n, C] ADC counts."""
        n = int(n)
        if n < 0:
            raise ValueError("read(n): n must be >= 0, got %d" % n)
        if self._pos == len(self._buf):
            self._refill()
        if n <= len(self._buf) - self._pos:          # the usual case: one slice
            out = self._buf[self._pos:self._pos + n]
            self._pos += n
            self.t += n
        else:
            parts = []
            left = n
            while left > 0:
                if self._pos == len(self._buf):
                    self._refill()
                k = min(left, len(self._buf) - self._pos)
                parts.append(self._buf[self._pos:self._pos + k])
                self._pos += k
                self.t += k
                left -= k
            out = np.concatenate(parts, axis=0)
        if self._pos == len(self._buf) and self._event_at == self.t:
            self._refill()      # so `gesture` is already the new one at a boundary
        return out
