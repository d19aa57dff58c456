"""The user's own signal-quality limits, measured on the training recording.

`fit_limits(recs, chs, window, hop, fs, adc_min, adc_max)` runs the device's
own check (`device.safety.quality.Quality`) over every window of every recorded
segment, window after window as the device sees them, and picks one limit per
channel and figure (the QUALITY_* fields, see `device.safety.quality`):

  upper limits (RUN, STEP, STEP_R, DRIFT, TREND, TREND_R, WTREND, WTREND_R): max over training
  x m + floor
  lower limits (DIFF, MAINS): min over training / m
  STEP, TREND, WTREND (counts) over the quiet windows (S_DIFF below the rest
  median x QUIET_X), STEP_R, TREND_R, WTREND_R (ratios) over the active ones

with the margin m chosen by cross-validation over repetitions (or recordings):
m = SAFETY x the largest factor by which one held-out group's extreme passes
the extreme of all the other groups (>= 1). The mains limit is judged on the
windows whose S_DIFF exceeds MAINS_DIFF (the user's rest median x MAINS_X),
the level above which a mains-dominated signal is a fault. LEVEL is the median
hop mean, DRIFT the baseline's distance from it (at least span / DRIFT_FLOOR_DIV).
Flat runs (S_RUN, QUALITY_RUN_MAX) are measured from each run's first sample
(QUALITY_RUN_REF = RUN_REF_FIRST, written with the limits): a quiet channel's
slow wander leaves that +/-FLAT_STEP band about as fast at any front-end
gain, whereas its steps shrink with the gain and would chain into runs as
long as a dropout's (at gain 500 up to the whole window: a lost electrode
then waits for a longer run before the hold).
"""

from array import array

import numpy as np

from device import hand_config
from device.safety import quality as dq

SAFETY = 1.5             # on top of the cross-validated margin
DRIFT_FLOOR_DIV = 16     # drift limit >= span / this (counts): a smaller offset is harmless
MAINS_X = 4.0            # mains gate: S_DIFF above the rest median x this
REST_LABEL = 0

QUIET_X = 4.0            # quiet window: mean |step| below the rest median x this


RUN_REF = dq.RUN_REF_FIRST  # the flat run's reference the limits are fitted with (QUALITY_RUN_REF)


class _Spec:
    def __init__(self, channels, window, hop, fs, adc_min, adc_max):
        self.channels, self.window, self.hop, self.fs = channels, window, hop, int(round(fs))
        self.adc_min, self.adc_max = adc_min, adc_max
        self.quality = None
        self.quality_run_ref = RUN_REF


def segment_stats(x, window, hop, fs, adc_min, adc_max, limits=None, run_ref=None):
    """Figures of every window of one continuous segment x [n, C] (counts):
    (stats [W, C, NSTAT], baseline [W, C] Q4, bad channel [W], reason [W]),
    exactly as the device computes them (same module, same state); `run_ref`:
    S_RUN's reference (device.safety.quality RUN_REF_*; None: RUN_REF, the fitted one)."""
    n, ch = x.shape
    spec = _Spec(ch, window, hop, fs, adc_min, adc_max)
    spec.quality = limits
    if run_ref is not None:
        spec.quality_run_ref = run_ref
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


def collect(recs, chs, window, hop, fs, adc_min, adc_max, limits=None):
    """Figures of all training windows: dict with stats [W, C, NSTAT],
    baseline [W, C], group [W] (repetition, or recording if any has only one),
    rest [W] (bool: the window's labels are all rest)."""
    out = {"stats": [], "baseline": [], "group": [], "rest": []}
    by_rep = all(len(set(r.segment_repetition.tolist())) >= 2 for r in recs)
    for i, r in enumerate(recs):
        for s, n, rep in segments(r):
            if n < window:
                continue
            st, bl, _, _ = segment_stats(r.emg[s:s + n][:, chs], window, hop, fs, adc_min, adc_max,
                                         limits)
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


def _limit(v, g, kind, floor=0):
    """(limit, training extreme, margin) of figure v [W] with groups g [W]."""
    if not len(v):
        return None, None, None
    m = SAFETY * _margin(v, g, kind)
    if kind == "max":
        return int(np.ceil(v.max() * m)) + floor, int(v.max()), round(m, 3)
    return max(0, int(np.floor(v.min() / m))), int(v.min()), round(m, 3)


def fit_limits(recs, chs, window, hop, fs, adc_min, adc_max):
    """QUALITY_* fields (dict name -> tuple, one int per channel; and
    QUALITY_RUN_REF, one int) and a report dict (per channel and field:
    training extreme, margin, limit; QUALITY_RUN_REF)."""
    ch = len(chs)
    span = adc_max - adc_min
    d = collect(recs, chs, window, hop, fs, adc_min, adc_max)
    st, g, rest = d["stats"], d["group"], d["rest"]
    sel = rest if rest.any() else np.ones(len(rest), dtype=bool)
    lim = np.zeros((ch, dq.NLIM), dtype=np.int64)
    rep = []
    for c in range(ch):
        row = {}
        x = st[:, c, :]
        rest_diff = float(np.median(x[sel, dq.S_DIFF]))
        quiet = x[:, dq.S_DIFF] < rest_diff * QUIET_X
        active = ~quiet
        if not quiet.any() or not active.any():
            quiet = active = np.ones(len(x), dtype=bool)
        level = int(np.median(x[:, dq.S_MEAN]))
        drift = np.abs(d["baseline"][:, c] - level)
        mains_gate = int(np.ceil(rest_diff * MAINS_X))
        gated = x[:, dq.S_DIFF] > mains_gate
        plan = (
            (dq.L_DIFF_MIN, x[:, dq.S_DIFF], g, "min", 0, "all windows"),
            (dq.L_RUN_MAX, x[:, dq.S_RUN], g, "max", 4, "all windows"),
            (dq.L_MAINS_Q8, x[gated, dq.S_MAINS], g[gated], "min", 0, "windows above the mains gate"),
            (dq.L_STEP_Q4, x[quiet, dq.S_STEP], g[quiet], "max", 16, "quiet windows"),
            (dq.L_STEP_R_Q4, x[active, dq.S_STEP_R], g[active], "max", 4, "active windows"),
            (dq.L_DRIFT_Q4, drift, g, "max", 16, "all windows"),
            (dq.L_TREND, np.abs(x[quiet, dq.S_TREND]), g[quiet], "max", 4, "quiet windows"),
            (dq.L_TREND_R_Q4, x[active, dq.S_TREND_R], g[active], "max", 4, "active windows"),
            (dq.L_WTREND, np.abs(x[quiet, dq.S_WTREND]), g[quiet], "max", 4, "quiet windows"),
            (dq.L_WTREND_R_Q4, x[active, dq.S_WTREND_R], g[active], "max", 4, "active windows"),
        )
        for L, v, gg, kind, floor, where in plan:
            val, ext, m = _limit(v, gg, kind, floor)
            if val is None:              # nothing above the mains gate: mains check off
                val = 0
            lim[c, L] = val
            row[dq.LIMIT_FIELDS[L]] = {"train": ext, "margin": m, "limit": val, "over": where}
        lim[c, dq.L_MAINS_DIFF] = mains_gate
        lim[c, dq.L_LEVEL_Q4] = level
        # a run never passes the window (the device refuses a limit above WINDOW): with the
        # margin a long training run could pass it
        lim[c, dq.L_RUN_MAX] = min(lim[c, dq.L_RUN_MAX], window)
        row[dq.LIMIT_FIELDS[dq.L_RUN_MAX]]["limit"] = int(lim[c, dq.L_RUN_MAX])
        lim[c, dq.L_STEP_Q4] = min(lim[c, dq.L_STEP_Q4], 16 * span)
        lim[c, dq.L_TREND] = min(lim[c, dq.L_TREND], 2 * span)
        lim[c, dq.L_WTREND] = min(lim[c, dq.L_WTREND], 2 * span)
        lim[c, dq.L_DRIFT_Q4] = min(max(lim[c, dq.L_DRIFT_Q4], 16 * span // DRIFT_FLOOR_DIV), 16 * span)
        for L in (dq.L_MAINS_DIFF, dq.L_LEVEL_Q4):
            row[dq.LIMIT_FIELDS[L]] = {"limit": int(lim[c, L])}
        row[dq.LIMIT_FIELDS[dq.L_DRIFT_Q4]]["limit"] = int(lim[c, dq.L_DRIFT_Q4])
        rep.append(row)
    fields = {name: tuple(int(v) for v in lim[:, L]) for L, name in enumerate(dq.LIMIT_FIELDS)}
    fields["QUALITY_RUN_REF"] = RUN_REF
    return fields, {"windows": int(len(st)), "channels": rep,
                    "QUALITY_RUN_REF": {"limit": RUN_REF, "over": "the flat run's reference: %s" % (
                        "its first sample" if RUN_REF == dq.RUN_REF_FIRST else "the previous sample")}}


def flat(fields):
    """The per-channel tuple the device's Quality reads (model.quality)."""
    ch = len(fields[dq.LIMIT_FIELDS[0]])
    return tuple(fields[name][c] for c in range(ch) for name in dq.LIMIT_FIELDS)
