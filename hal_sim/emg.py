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
  each gesture change. Each session (seed) also scales every electrode's gain
  by a lognormal factor (sigma 0.10: the electrodes never sit exactly where
  they sat when the training data were recorded).

Front end and ADC (the board): AD620 instrumentation amplifier G = 100 (as in
the paper), second stage G = 10, total `GAIN` = 1000 V/V; output biased at mid
rail 1.65 V; 12-bit ADC at 3.3 V reference: counts = round(2048 + v * GAIN /
(3.3 V / 4096)), clipped to 0..4095 (amplifier saturation). One count is
`UV_PER_COUNT` = 0.806 uV at the electrodes.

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
GAIN = 1000.0                    # front-end voltage gain (AD620 x100, then x10)
COUNTS_PER_UV = GAIN * 1e-6 / (VREF_V / (1 << ADC_BITS))
UV_PER_COUNT = 1.0 / COUNTS_PER_UV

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
SESSION_GAIN_SPREAD = 0.10       # lognormal sigma of electrode gain per session (re-donning)


def emg_psd(f, fl, fh):
    """Shwedyk surface-EMG power spectrum shape (unnormalised) at `f` Hz."""
    f2 = np.asarray(f, dtype=float) ** 2
    return fh ** 4 * f2 / ((f2 + fl ** 2) * (f2 + fh ** 2) ** 2)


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


def to_counts(uv):
    """Electrode microvolts -> ADC counts (int32), as the board's front end + ADC."""
    return np.clip(np.rint(ADC_MID + np.asarray(uv) * COUNTS_PER_UV), ADC_MIN, ADC_MAX).astype(np.int32)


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
        self._fluct = _sines(rng, m, FLUCT_TERMS, FLUCT_HZ, np.full(m, subjects.FLUCT_CV))

    def _make(self, k):
        m = self._H.shape[0]
        w = np.concatenate((self._tail, self._white.standard_normal((m, CHUNK))), axis=1)
        self._tail = w[:, -(FIR_TAPS - 1):]
        y = np.fft.irfft(np.fft.rfft(w, self._nfft, axis=1) * self._H, self._nfft, axis=1)
        y = y[:, FIR_TAPS - 1:FIR_TAPS - 1 + CHUNK]
        t = (k * CHUNK + np.arange(CHUNK)) / self.fs
        return y * (1.0 + _eval_sines(self._fluct, t))


class Background(_Chunked):
    """[C, n] microvolts of everything that is not muscle: noise, mains,
    baseline wander and DC offset."""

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
        return (self._offset + self._noise * self._rng.standard_normal((c, CHUNK)) + mains
                + _eval_sines(self._wander, t))


class SimEMG:
    """EMG source following a gesture timeline: a `Scenario`, or a gesture set
    with `set_gesture` (which overrides the scenario from the current sample
    until `set_gesture(None)`). `read(n)` -> int32 [n, C] ADC counts."""

    adc_min = ADC_MIN
    adc_max = ADC_MAX
    adc_bits = ADC_BITS
    gain = GAIN

    def __init__(self, subject, scenario=None, seed=1, fs=config.FS_HZ):
        self.subject = subject
        self.scenario = scenario
        self.fs = int(fs)
        self.seed = int(seed)
        self.channels = subject.channels
        self.channel_names = tuple(subject.muscles)
        self.class_names = subject.class_names
        self._carriers = MuscleCarriers(subject, self.fs, self.seed)
        self._background = Background(subject, self.fs, self.seed)
        self._events = np.random.default_rng(np.random.SeedSequence([0xE36C, subject.seed, self.seed, 2]))
        session_gain = np.exp(self._events.normal(0.0, SESSION_GAIN_SPREAD, self.channels))
        self._mix = subject.mixing_uv() * session_gain[:, None]
        self._rep_force = subjects.REP_FORCE_RANGE
        self._rep_jitter = subjects.REP_JITTER
        self._ramp_on = max(1, int(round(subject.ramp_on_ms * 1e-3 * self.fs)))
        self._ramp_off = max(1, int(round(subject.ramp_off_ms * 1e-3 * self.fs)))
        self.t = 0                               # next sample index
        self._override = None
        g0 = scenario.gesture_at(0) if scenario is not None else config.REST
        tgt = subject.patterns[g0].copy()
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

    def _segment(self, t0, a0, target, artifact):
        rising = target > a0
        ramp = np.where(rising, self._ramp_on, self._ramp_off).astype(float)
        seg = {"t0": t0, "a0": a0, "d": target - a0, "ramp": ramp[:, None], "art": None,
               "settled_at": t0 + int(ramp.max())}
        if artifact:
            c = self.channels
            ev = self._events
            amp = self.subject.artifact_uv * ev.uniform(0.3, 1.0, c) * ev.choice((-1.0, 1.0), c)
            seg["art"] = (amp[:, None], ev.uniform(*ARTIFACT_HZ, c)[:, None],
                          ev.uniform(0, 2 * np.pi, c)[:, None])
            seg["art_until"] = t0 + int(6 * ARTIFACT_TAU_S * self.fs)
        return seg

    def _activation_at(self, t):
        s = self._seg
        r = np.clip((t - s["t0"]) / s["ramp"][:, 0], 0.0, 1.0)
        return s["a0"] + s["d"] * (0.5 - 0.5 * np.cos(np.pi * r))

    def _transition(self, g):
        a_now = self._activation_at(self.t)
        pat = self.subject.patterns[g]
        jitter = np.exp(self._events.normal(0.0, self._rep_jitter, len(pat)))
        effort = self._events.uniform(*self._rep_force) if g != config.REST else 1.0
        target = pat * effort * jitter
        self._seg = self._segment(self.t, a_now, target, artifact=True)
        self.gesture = g
        self.transitions.append((self.t, g))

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
            r = np.minimum(tt[None, :] / s["ramp"], 1.0)
            act = s["a0"][:, None] + s["d"][:, None] * (0.5 - 0.5 * np.cos(np.pi * r))
        e = act * car
        # explicit sum over muscles (not a BLAS matmul) so every sample is
        # computed the same way whatever the block length
        uv = self._background.get(t0, n) + self._mix[:, 0:1] * e[0]
        for j in range(1, e.shape[0]):
            uv = uv + self._mix[:, j:j + 1] * e[j]
        if s["art"] is not None and t0 < s["art_until"]:
            amp, f, ph = s["art"]
            k = min(n, s["art_until"] - t0)
            dt = (np.arange(t0, t0 + k) - s["t0"]) / self.fs
            uv[:, :k] += amp * np.exp(-dt / ARTIFACT_TAU_S) * np.sin(2 * np.pi * f * dt + ph)
        return np.ascontiguousarray(to_counts(uv).T)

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
