"""Signal statistics of labelled EMG segments, one definition for real (3DC)
and simulated recordings (used by `measure_3dc.py` and `sim_realism.py`).

Input: `Seg` tuples (start, length, label, repetition, block) into an EMG
array [n, C] (any counts; offsets are removed per window). Windows are
WIN_MS long with hop HOP_MS (times, not samples, so 1000 Hz and 2000 Hz
recordings are measured alike). "Steady" windows start >= STEADY_S after the
segment start and end before its last END_GUARD_S.
"""

from collections import namedtuple

import numpy as np

Seg = namedtuple("Seg", "start length label rep block")

WIN_MS = 128.0
HOP_MS = 32.0
STEADY_S = 1.0
END_GUARD_S = 0.2
RAMP_WIN_MS = 64.0          # finer windows for the onset envelope
RAMP_HOP_MS = 16.0
RAMP_SEARCH_S = 2.5         # onset must be reached within this
BURST_X = 2.5               # a rest window above this x the rest median is a burst
MAINS_BAND = (0.9, 1.1)     # relative to the mains frequency
DRIFT_EARLY_S = (1.0, 2.5)  # drift within a hold: these window starts (s into the segment) ...
DRIFT_LATE_S = 3.3          # ... against those from here to the segment's end guard
PRE_MS = 100.0              # the start of an active segment, before the movement ...
PRE_STILL = 0.5             # ... if its mean log RMS over rest is below this (not yet moving)


def segments_of(starts, lengths, labels_at_start, reps, blocks=None):
    blocks = np.zeros(len(starts), int) if blocks is None else blocks
    return [Seg(int(s), int(n), int(y), int(r), int(b))
            for s, n, y, r, b in zip(starts, lengths, labels_at_start, reps, blocks)]


def window_rms(x, fs, win_ms=WIN_MS, hop_ms=HOP_MS):
    """(t0 [W] seconds from the start of x, RMS [W, C]) of windows with their mean removed."""
    w = int(round(win_ms * 1e-3 * fs))
    h = int(round(hop_ms * 1e-3 * fs))
    if len(x) < w:
        return np.zeros(0), np.zeros((0, x.shape[1]))
    idx = np.arange(0, len(x) - w + 1, h)
    out = np.empty((len(idx), x.shape[1]))
    for i, a in enumerate(idx):
        seg = x[a:a + w]
        out[i] = np.sqrt(np.mean((seg - seg.mean(axis=0)) ** 2, axis=0))
    return idx / fs, out


def _seg_windows(emg, fs, s, **kw):
    t, r = window_rms(emg[s.start:s.start + s.length].astype(float), fs, **kw)
    return t, r


def steady_mask(t, length_s, win_ms=WIN_MS):
    return (t >= STEADY_S) & (t + win_ms * 1e-3 <= length_s - END_GUARD_S)


def _rms(x):
    x = np.asarray(x, dtype=float)
    return np.sqrt(np.mean((x - x.mean(axis=0)) ** 2, axis=0))


def subject_stats(emg, fs, segs, rest=0, mains_hz=None):
    """Dict of physiology statistics of one participant (all segments given)."""
    per = []
    for s in segs:
        t, r = _seg_windows(emg, fs, s)
        m = steady_mask(t, s.length / fs)
        per.append((s, t, r, m))
    c = emg.shape[1]
    rest_w = np.concatenate([r[m] for s, t, r, m in per if s.label == rest])
    rest_rms = np.median(rest_w, axis=0)                                 # [C]
    labels = sorted({s.label for s in segs if s.label != rest})
    # segment steady log level per channel, relative to rest
    lev = {}
    for s, t, r, m in per:
        if m.sum() >= 3:
            lev[s] = np.log(np.median(r[m], axis=0) / rest_rms)
    pattern = np.array([np.mean([lev[s] for s in lev if s.label == g], axis=0) for g in labels])
    # repetition-to-repetition: effort (mean over channels) and per-channel jitter
    eff, jit, block_dev = [], [], {}
    for g in labels:
        ss = [s for s in lev if s.label == g]
        mean_g = np.mean([lev[s] for s in ss], axis=0)
        for s in ss:
            d = lev[s] - mean_g
            eff.append(d.mean())
            jit.extend(d - d.mean())
            block_dev.setdefault(s.block, []).append(d)
    blocks = sorted(block_dev)
    block_shift = (np.mean(block_dev[blocks[-1]], axis=0) - np.mean(block_dev[blocks[0]], axis=0)
                   if len(blocks) > 1 else np.zeros(c))
    # within a hold: spread of log window RMS around the segment's median
    hold_sd = [np.std(np.log(r[m] / np.median(r[m], axis=0)), axis=0).mean()
               for s, t, r, m in per if s.label != rest and m.sum() >= 5]
    rest_sd = [np.std(np.log(r[m] / np.median(r[m], axis=0)), axis=0).mean()
               for s, t, r, m in per if s.label == rest and m.sum() >= 5]
    # rest from one elicitation to the next (each relaxes differently): segment
    # levels within a block, common part (mean over channels) and per channel,
    # without the block's first rest; that one (the arm not yet settled after a
    # break) as its RMS-over-channels log deviation from the block's other rests
    rl_dev, first_dev = [], []
    for b in sorted({s.block for s in lev if s.label == rest}):
        lb = [lev[s] for s in sorted((s for s in lev if s.label == rest and s.block == b), key=lambda s: s.start)]
        if len(lb) > 2:
            others = np.array(lb[1:])
            rl_dev.extend(others - others.mean(axis=0))
            first_dev.append(float(np.sqrt(np.mean((lb[0] - others.mean(axis=0)) ** 2))))
    rl_dev = np.array(rl_dev) if rl_dev else np.full((1, c), np.nan)
    rest_rep_level = float(np.std(rl_dev.mean(axis=1)))
    rest_rep_jitter = float(np.std(rl_dev - rl_dev.mean(axis=1, keepdims=True)))
    rest_first = float(np.sqrt(np.mean(np.square(first_dev)))) if first_dev else float("nan")
    # before the movement: the first PRE_MS of active segments that have not
    # started yet (mean log ratio over channels < PRE_STILL), per gesture mean
    # over repetitions (the preparation is the same each time), RMS over
    # gestures and channels; nan if every elicitation starts already moving
    n_pre = int(round(PRE_MS * 1e-3 * fs))
    pre = []
    for g in labels:
        v = np.array([np.log(_rms(emg[s.start:s.start + n_pre]) / rest_rms) for s in segs if s.label == g])
        still = v[v.mean(axis=1) < PRE_STILL] if len(v) else v
        if len(still) >= 2:
            pre.append(still.mean(axis=0))
    pre_dev = float(np.sqrt(np.mean(np.square(pre)))) if pre else float("nan")
    # slow drift within a hold: log RMS of the late part (DRIFT_LATE_S) minus the
    # early part (DRIFT_EARLY_S) of each active segment; mean and sd of its channel
    # mean (effort eases off, and by how much varies) and median RMS over channels
    # of the rest (the pattern drifts)
    d_lev, d_pat = [], []
    for s, t, r, m in per:
        if s.label == rest:
            continue
        a = (t >= DRIFT_EARLY_S[0]) & (t < DRIFT_EARLY_S[1])
        b = (t >= DRIFT_LATE_S) & (t + WIN_MS * 1e-3 <= s.length / fs - END_GUARD_S)
        if a.sum() >= 5 and b.sum() >= 5:
            d = np.log(r[b]).mean(axis=0) - np.log(r[a]).mean(axis=0)
            d_lev.append(d.mean())
            d_pat.append(float(np.sqrt(np.mean((d - d.mean()) ** 2))))
    tot = rest_w.mean(axis=1)
    burst = float(np.mean(tot > BURST_X * np.median(tot)))
    ramps, overshoot = onset_ramps(emg, fs, segs, rest)
    mdf_act = median_frequency(emg, fs, [s for s in segs if s.label != rest])
    mdf_rest = median_frequency(emg, fs, [s for s in segs if s.label == rest])
    out = {
        "rest_rms": rest_rms.tolist(),
        "pattern_log": pattern.tolist(),                  # [active class, C] log(RMS / rest RMS)
        "rms_ratio": [float(np.exp(p).mean()) for p in pattern],
        "effort_log_sd": float(np.std(eff)),
        "jitter_log_sd": float(np.std(jit)),
        "block_shift_log_sd": float(np.std(block_shift)),
        "hold_log_sd": float(np.median(hold_sd)),
        "rest_log_sd": float(np.median(rest_sd)),
        "rest_burst_frac": burst,
        "rest_rep_level_log_sd": rest_rep_level,          # rest level between elicitations (all channels)
        "rest_rep_jitter_log_sd": rest_rep_jitter,        # ... and per channel around it
        "rest_first_log_dev": rest_first,                 # the first rest of a block, off the others
        "pre_log_dev": pre_dev,                           # rest just before a movement, off the rest segments
        "hold_drift_level_log_mean": float(np.mean(d_lev)) if d_lev else float("nan"),  # late - early part of a hold
        "hold_drift_level_log_sd": float(np.std(d_lev)) if d_lev else float("nan"),
        "hold_drift_pattern_log": float(np.median(d_pat)) if d_pat else float("nan"),
        "ramp_ms": float(np.median(ramps)) if ramps else float("nan"),
        "overshoot": float(np.median(overshoot)) if overshoot else float("nan"),
        "mdf_hz": mdf_act,
        "mdf_rest_hz": mdf_rest,
    }
    if mains_hz:
        out["mains_frac"] = mains_fraction(emg, fs, [s for s in segs if s.label == rest], mains_hz)
    return out


def onset_ramps(emg, fs, segs, rest=0):
    """Per active segment: (ms from the segment start until the 3-channel log
    RMS pattern first comes within its steady spread, overshoot = peak of the
    mean-channel RMS in the first second / steady median)."""
    ramps, over = [], []
    for s in segs:
        if s.label == rest:
            continue
        t, r = _seg_windows(emg, fs, s, win_ms=RAMP_WIN_MS, hop_ms=RAMP_HOP_MS)
        m = steady_mask(t, s.length / fs, RAMP_WIN_MS)
        if m.sum() < 10:
            continue
        lg = np.log(np.maximum(r, 1e-6))
        ref = np.median(lg[m], axis=0)
        d = np.linalg.norm(lg - ref, axis=1)
        thr = np.percentile(d[m], 75)
        search = t + RAMP_WIN_MS * 1e-3 <= RAMP_SEARCH_S
        hit = np.flatnonzero(search & (d <= thr))
        tend = t + RAMP_WIN_MS * 1e-3       # window end: when the pattern is there
        ramps.append(1000.0 * (tend[hit[0]] if len(hit) else RAMP_SEARCH_S))
        tot = r.mean(axis=1)
        first = t + RAMP_WIN_MS * 1e-3 <= 1.0
        over.append(float(tot[first].max() / np.median(tot[m])))
    return ramps, over


def _steady_windows(emg, fs, segs, n):
    out = []
    for s in segs:
        x = emg[s.start:s.start + s.length].astype(float)
        a0 = int(STEADY_S * fs)
        a1 = s.length - int(END_GUARD_S * fs) - n
        for a in range(a0, a1 + 1, n):
            w = x[a:a + n]
            out.append(w - w.mean(axis=0))
    return np.array(out)


def spectrum(emg, fs, segs, win_ms=WIN_MS):
    """(freqs, mean power over steady windows and channels) with a Hann window."""
    n = int(round(win_ms * 1e-3 * fs))
    w = _steady_windows(emg, fs, segs, n)
    if len(w) == 0:
        return np.zeros(0), np.zeros(0)
    han = np.hanning(n)[None, :, None]
    p = np.abs(np.fft.rfft(w * han, axis=1)) ** 2          # [W, F, C]
    # each channel normalised to unit power so loud channels do not dominate
    p = p / p.sum(axis=1, keepdims=True)
    return np.fft.rfftfreq(n, 1.0 / fs), p.mean(axis=(0, 2))


def median_frequency(emg, fs, segs):
    f, p = spectrum(emg, fs, segs)
    if len(p) == 0:
        return float("nan")
    p = p.copy()
    p[0] = 0.0
    c = np.cumsum(p) - 0.5 * p          # cumulative power at each bin's centre
    return float(np.interp(0.5 * p.sum(), c, f))


def mains_fraction(emg, fs, segs, mains_hz):
    """Fraction of the rest power within +/-10 % of the mains frequency
    (0.5 s windows, minus the same band's share of a flat spectrum)."""
    f, p = spectrum(emg, fs, segs, win_ms=500.0)
    band = (f >= MAINS_BAND[0] * mains_hz) & (f <= MAINS_BAND[1] * mains_hz)
    return float(p[band].sum() / p.sum())
