"""The user's own signal-quality limits, measured on the training recording.

`fit_limits(recs, chs, window, hop, fs, adc_min, adc_max)` runs the device's
own check (`device.quality.Quality`, no limits) over every window of every
recorded segment, window after window as the device sees them, and picks one
limit per channel and figure (the QUALITY_* fields, see `device.quality`):

  upper limits (RUN, MAINS, STEP, RANGE, DRIFT): limit = max over training x m
  lower limit (DIFF): limit = min over training / m

with the margin m chosen by cross-validation over repetitions (or recordings):
m = SAFETY x the largest factor by which one held-out group's extreme exceeds
the extreme of all the other groups (>= 1). The mains limit is judged on the
windows whose sum(|d|) exceeds MAINS_ABS (the user's rest level x
MAINS_ABS_X), the level above which a mains-dominated signal is a fault.
FLOORS keep every limit clear of quantisation (1 count, 1 sample).
"""

from array import array

import numpy as np

from device import hand_config
from device import quality as dq

SAFETY = 1.5             # on top of the cross-validated margin
DRIFT_FLOOR_DIV = 16     # drift limit >= span / this (counts): a smaller offset is harmless
MAINS_ABS_PCT = 50.0     # rest-window percentile of sum(|d|) ...
MAINS_ABS_X = 4.0        # ... times this = MAINS_ABS
MAINS_MIN_Q8 = 128       # mains-dominated: the 50/60 Hz phasor carries >= half of sum(|d|)
COH_CAP_Q4 = 800         # coherence limit never above this (a steady tone reads >= 900)
REST_LABEL = 0

#: limit -> (figure, "max" or "min", floor added (max) / lower bound)
RULES = {
    dq.L_DIFF_MIN: (dq.S_DIFF, "min", 1),
    dq.L_RUN_MAX: (dq.S_RUN, "max", 4),
    dq.L_STEP_Q4: (dq.S_STEP, "max", 16),
    dq.L_RANGE_Q4: (dq.S_RANGE, "max", 4),
    dq.L_DRIFT_Q4: (dq.S_DRIFT, "max", 16),
}


class _Spec:
    def __init__(self, channels, window, hop, fs, adc_min, adc_max):
        self.channels, self.window, self.hop, self.fs = channels, window, hop, int(round(fs))
        self.adc_min, self.adc_max = adc_min, adc_max
        self.quality = None


def segment_stats(x, window, hop, fs, adc_min, adc_max, limits=None):
    """Figures of every window of one continuous segment x [n, C] (counts):
    (stats [W, C, NSTAT], baseline [W, C] Q4, bad channel [W], reason [W]),
    exactly as the device computes them (same module, same state)."""
    n, ch = x.shape
    spec = _Spec(ch, window, hop, fs, adc_min, adc_max)
    spec.quality = limits
    q = dq.Quality(spec, hand_config)
    planar = np.ascontiguousarray((np.asarray(x, dtype=np.int64) - adc_min).T).astype(np.uint16)
    buf = array("H", planar.tobytes())
    clipped = array("i", bytes(4 * ch))
    starts = range(0, n - window + 1, hop)
    st = np.zeros((len(starts), ch, dq.NSTAT), dtype=np.int64)
    bl = np.zeros((len(starts), ch), dtype=np.int64)
    bad = np.zeros(len(starts), dtype=np.int64)
    why = np.zeros(len(starts), dtype=np.int64)
    span = adc_max - adc_min
    for k, s in enumerate(starts):
        for c in range(ch):
            w = planar[c, s:s + window]
            clipped[c] = int(np.count_nonzero((w == 0) | (w == span)))
        bad[k] = q.check(buf, s, clipped)
        why[k] = q.reason
        st[k] = np.frombuffer(bytes(q.stats), dtype=np.int32).reshape(ch, dq.NSTAT)
        bl[k] = np.frombuffer(bytes(q.baseline), dtype=np.int32)
    return st, bl, bad, why


def segments(rec):
    """(start, length, repetition) of each recorded segment."""
    return [(int(s), int(n), int(r)) for s, n, r in
            zip(rec.segment_starts, rec.segment_lengths, rec.segment_repetition)]


def collect(recs, chs, window, hop, fs, adc_min, adc_max):
    """Figures of all training windows: dict with stats [W, C, NSTAT],
    baseline [W, C], group [W] (repetition, or recording if any has only one),
    rest [W] (bool: the window's labels are all rest)."""
    out = {"stats": [], "baseline": [], "group": [], "rest": []}
    by_rep = all(len(set(r.segment_repetition.tolist())) >= 2 for r in recs)
    for i, r in enumerate(recs):
        for s, n, rep in segments(r):
            if n < window:
                continue
            st, bl, _, _ = segment_stats(r.emg[s:s + n][:, chs], window, hop, fs, adc_min, adc_max)
            lab = r.labels[s:s + n]
            starts = np.arange(0, n - window + 1, hop)
            out["stats"].append(st)
            out["baseline"].append(bl)
            out["group"].append(np.full(len(st), rep if by_rep else i))
            out["rest"].append(np.array([bool(np.all(lab[a:a + window] == REST_LABEL)) for a in starts]))
    return {k: np.concatenate(v) for k, v in out.items()}


def _margin(v, g, kind):
    """Cross-validated factor by which a held-out group's extreme of v passes
    the others' (>= 1)."""
    m = 1.0
    groups = np.unique(g)
    if len(groups) < 2:
        return m
    for grp in groups:
        held, rest = v[g == grp], v[g != grp]
        if not len(held) or not len(rest):
            continue
        if kind == "max":
            a, b = float(held.max()), float(rest.max())
            if b > 0:
                m = max(m, a / b)
        else:
            a, b = float(held.min()), float(rest.min())
            if a > 0:
                m = max(m, b / a)
    return m


def fit_limits(recs, chs, window, hop, fs, adc_min, adc_max):
    """QUALITY_* fields (dict name -> tuple, one int per channel) and a report
    dict (per channel: training extreme, margin, limit)."""
    d = collect(recs, chs, window, hop, fs, adc_min, adc_max)
    st, g, rest = d["stats"], d["group"], d["rest"]
    ch = len(chs)
    lim = np.zeros((ch, dq.NLIM), dtype=np.int64)
    rep = []
    for c in range(ch):
        row = {}
        for L, (S, kind, floor) in RULES.items():
            v = st[:, c, S]
            m = SAFETY * _margin(v, g, kind)
            if kind == "max":
                val = int(np.ceil(v.max() * m)) + floor
            else:
                val = max(0, int(np.floor(v.min() / m)))
            lim[c, L] = val
            row[dq.LIMIT_FIELDS[L]] = {"train": int(v.max() if kind == "max" else v.min()),
                                       "margin": round(m, 3), "limit": val}
        ab = st[:, c, dq.S_ABS]
        ref = ab[rest] if rest.any() else ab
        lim[c, dq.L_MAINS_ABS] = int(np.ceil(np.percentile(ref, MAINS_ABS_PCT) * MAINS_ABS_X))
        act = ab > lim[c, dq.L_MAINS_ABS]
        coh = st[:, c, dq.S_COH]
        lim[c, dq.L_MAINS_Q8] = MAINS_MIN_Q8
        if act.any():
            m = SAFETY * _margin(coh[act], g[act], "max")
            lim[c, dq.L_COH_Q4] = min(COH_CAP_Q4, int(np.ceil(coh[act].max() * m)) + 16)
        else:
            m = None
            lim[c, dq.L_COH_Q4] = COH_CAP_Q4
        row["QUALITY_COH_Q4"] = {"train": int(coh[act].max()) if act.any() else None,
                                 "margin": None if m is None else round(m, 3),
                                 "limit": int(lim[c, dq.L_COH_Q4])}
        row["QUALITY_MAINS_ABS"] = {"limit": int(lim[c, dq.L_MAINS_ABS])}
        lim[c, dq.L_LEVEL_Q4] = int(np.median(st[:, c, dq.S_MEAN]))
        row["QUALITY_LEVEL_Q4"] = {"limit": int(lim[c, dq.L_LEVEL_Q4])}
        rep.append(row)
    # drift is measured from the level just chosen: recompute from the baselines
    for c in range(ch):
        dr = np.abs(d["baseline"][:, c] - lim[c, dq.L_LEVEL_Q4])
        m = SAFETY * _margin(dr, g, "max")
        lim[c, dq.L_DRIFT_Q4] = max(int(np.ceil(dr.max() * m)) + RULES[dq.L_DRIFT_Q4][2],
                                    16 * (adc_max - adc_min) // DRIFT_FLOOR_DIV)
        rep[c]["QUALITY_DRIFT_Q4"] = {"train": int(dr.max()), "margin": round(m, 3),
                                      "limit": int(lim[c, dq.L_DRIFT_Q4])}
    fields = {name: tuple(int(v) for v in lim[:, L]) for L, name in enumerate(dq.LIMIT_FIELDS)}
    return fields, {"windows": int(len(st)), "channels": rep}


def flat(fields):
    """The per-channel tuple the device's Quality reads (model.quality)."""
    ch = len(fields[dq.LIMIT_FIELDS[0]])
    return tuple(fields[name][c] for c in range(ch) for name in dq.LIMIT_FIELDS)
