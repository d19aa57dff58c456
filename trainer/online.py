"""Online (user-felt) scores of per-segment decision streams: one definition,
used by `benchmarks/online_replay.py` (test replays through the device `App`)
and by `trainer.calibrate` (cross-validated training replays).

A segment is one elicitation: its label, its length in ms, and per window the
window's end time from the segment start (ms), the raw class, the smoothed
decision and the servo travel of that window (degrees, summed over servos; 0
where not replayed through servos), and `start`, the decision running when the
segment begins: rest for a segment replayed from a fresh start (3DC's one file
per elicitation), the previous segment's last decision where a continuous
recording is replayed on (a direct gesture -> gesture change, a release).
Continuing the decision that was running at the start is never a start.

Scores (`score(segments, rest)`):
  rest_onsets          decisions leaving rest during rest segments (count)
  false_starts         the decision changes to a movement other than the
                       segment's label (any movement in a rest segment), count
                       over all segments: `python -m hal_sim`'s false movements
  false_starts_per_min ... per minute of all segments
  wrong_starts         false starts in active segments (count), and
  wrong_starts_per_segment  per active segment
  rest_onsets_per_min  ... per minute of rest segment, with an exact Poisson
                       95 % interval (`rest_onsets_ci_per_min`)
  rest_travel_deg_per_min  servo travel during rest segments, degrees/min
  wrong_first          active segments where a movement other than the label is
                       started before the first correct decision (or, if it is
                       never correct, anywhere), fraction
  within_300ms, within_500ms  active segments whose first correct decision ends
                       at or before 300 / 500 ms after the user's EMG onset
                       (`mark_onsets`; the segment start where none is marked),
                       fraction
  median_time_to_correct_ms  the same time, median over active segments, a
                       never-correct one counting as infinitely late (None if
                       that is the median)
  mean_time_to_correct_ms    the mean, a never-correct segment counting as its length
  within_300ms_from_cue, within_500ms_from_cue, median_time_to_correct_from_cue_ms
                       the same from the segment start (the prompt), which
                       includes the user's reaction time
  median_emg_onset_ms  median EMG onset over active segments (ms after the start)
  steady_correct       windows ending >= STEADY_MS after an active segment's
                       EMG onset whose decision is the label, fraction
  steady_correct_from_cue  the same from the segment start
  window_accuracy      raw classifier == label over every window, fraction

Timing from the EMG onset is the delay the user feels: the hand cannot answer
muscles that have not started. In a cued recording (3DC: one file per
elicitation, started at the prompt) a user's muscles start up to several
hundred ms after the segment start, and that reaction time is no delay of the
hand's. The onset is found on the segment's own activity by a fixed rule (not
fitted; `trainer fit` and `trainer refit` use it for their training labels
too): the first window whose mean activity has risen ONSET_FRACTION of the way
from the user's rest level (the median of the rest segments scored with it) to
the segment's held level (its median from STEADY_MS on); the onset is that
window's *start*, the earliest time it can have begun, so the delay is never
understated by the window's length.
"""

import math

import numpy as np

STEADY_MS = 500.0
ONSET_FRACTION = 0.1      # of the rise from rest to the held level: the EMG onset (a low, conservative mark)


class Segment:
    """One replayed segment (see the module docstring); arrays per window."""

    def __init__(self, label, ms, t_ms, raw, dec, travel_deg=None, start=None, speed_q8=None,
                 level_q4=None):
        self.label = int(label)
        self.onset_ms = 0.0         # the user's EMG onset (ms from the start), `mark_onsets`
        self.start = None if start is None else int(start)   # None: rest (a fresh start)
        self.ms = float(ms)
        self.t_ms = np.asarray(t_ms, dtype=np.float64)
        self.raw = np.asarray(raw, dtype=np.int64)
        self.dec = np.asarray(dec, dtype=np.int64)
        self.travel_deg = (np.zeros(len(self.dec)) if travel_deg is None
                           else np.asarray(travel_deg, dtype=np.float64))
        # per window: the commanded speed fraction (Q8) and the mean activity (Q4 counts)
        self.speed_q8 = None if speed_q8 is None else np.asarray(speed_q8, dtype=np.int64)
        self.level_q4 = None if level_q4 is None else np.asarray(level_q4, dtype=np.int64)


def _poisson_cdf(n, mu):
    # P(X <= n) for X ~ Poisson(mu)
    if mu <= 0:
        return 1.0
    term = math.exp(-mu)
    tot = term
    for k in range(1, n + 1):
        term *= mu / k
        tot += term
    return min(1.0, tot)


def poisson_ci(n, level=0.95):
    """Exact (Garwood) interval of a Poisson mean from one count `n`."""
    a = (1.0 - level) / 2.0

    def solve(f, lo, hi):
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if f(mid):
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    top = 10.0 + 10.0 * n
    upper = solve(lambda mu: _poisson_cdf(n, mu) > a, 0.0, top)
    lower = 0.0 if n == 0 else solve(lambda mu: 1.0 - _poisson_cdf(n - 1, mu) < a, 0.0, top)
    return lower, upper


def first_correct_ms(seg):
    """End time (ms) of the first window deciding the label, inf if none."""
    hit = np.nonzero(seg.dec == seg.label)[0]
    return float(seg.t_ms[hit[0]]) if hit.size else math.inf


def emg_onset_ms(seg, rest_level_q4, window_ms):
    """The EMG onset of an active segment (ms from its start; module docstring):
    the start of the first window whose `level_q4` reaches rest +
    ONSET_FRACTION x (held - rest); 0.0 when the first window already does, or
    the segment has no held part, no rise above rest, or no levels."""
    if seg.level_q4 is None or not len(seg.level_q4):
        return 0.0
    lv = seg.level_q4.astype(np.float64)
    held_m = seg.t_ms >= STEADY_MS
    if not held_m.any():
        return 0.0
    held = float(np.median(lv[held_m]))
    if held <= rest_level_q4:
        return 0.0
    hit = np.nonzero(lv >= rest_level_q4 + ONSET_FRACTION * (held - rest_level_q4))[0]
    if not hit.size:
        return 0.0
    return max(0.0, float(seg.t_ms[hit[0]]) - window_ms)


def mark_onsets(segments, rest, window_ms):
    """Set `onset_ms` of every active segment of ONE user's `segments`, against
    the median `level_q4` of their rest segments (no rest levels: onsets stay
    0.0, timing from the segment start). Returns the rest level (Q4) or None."""
    lv = [s.level_q4 for s in segments if s.label == rest and s.level_q4 is not None and len(s.level_q4)]
    if not lv:
        return None
    r = float(np.median(np.concatenate(lv)))
    for s in segments:
        if s.label != rest:
            s.onset_ms = emg_onset_ms(s, r, window_ms)
    return r


def _prev(seg, rest):
    """Per window, the decision before it (`seg.start`, or rest, before the first)."""
    return np.concatenate([[rest if seg.start is None else seg.start], seg.dec[:-1]])


def _starts(seg, rest):
    """Per window: True where the decision changes to a movement other than the label."""
    d = seg.dec
    return (d != rest) & (d != seg.label) & (d != _prev(seg, rest))


def wrong_first(seg, rest):
    """True if a movement other than the label is started before the label is
    decided (the decision running at the segment start continuing is no start)."""
    hit = np.nonzero(seg.dec == seg.label)[0]
    st = _starts(seg, rest)
    return bool(np.any(st[:hit[0]] if hit.size else st))


def false_starts(seg, rest):
    """Windows where the decision changes to a movement other than the label."""
    return int(np.sum(_starts(seg, rest)))


def rest_onsets(seg, rest):
    """Windows where the decision leaves rest (before the first: `seg.start`)."""
    d = seg.dec
    return int(np.sum((d != rest) & (_prev(seg, rest) == rest)))


def score(segments, rest):
    """The scores of the module docstring over `segments` (pooled)."""
    rest_segs = [s for s in segments if s.label == rest]
    act = [s for s in segments if s.label != rest]
    minutes = sum(s.ms for s in rest_segs) / 60000.0
    minutes_all = sum(s.ms for s in segments) / 60000.0
    n_on = sum(rest_onsets(s, rest) for s in rest_segs)
    n_false_rest = sum(false_starts(s, rest) for s in rest_segs)
    n_wrong = sum(false_starts(s, rest) for s in act)
    travel = sum(float(s.travel_deg.sum()) for s in rest_segs)
    lo, hi = poisson_ci(n_on)
    cue = np.array([first_correct_ms(s) for s in act]) if act else np.zeros(0)
    onsets = np.array([s.onset_ms for s in act]) if act else np.zeros(0)
    firsts = np.maximum(cue - onsets, 0.0)     # from the EMG onset (inf stays inf)
    steady_ok = steady_n = cue_ok = cue_n = 0
    for s in act:
        m = s.t_ms >= s.onset_ms + STEADY_MS
        steady_n += int(m.sum())
        steady_ok += int(np.sum(s.dec[m] == s.label))
        m = s.t_ms >= STEADY_MS
        cue_n += int(m.sum())
        cue_ok += int(np.sum(s.dec[m] == s.label))
    n_win = sum(len(s.raw) for s in segments)
    n_ok = sum(int(np.sum(s.raw == s.label)) for s in segments)
    med = float(np.median(firsts)) if act else math.inf
    med_cue = float(np.median(cue)) if act else math.inf
    capped = [min(f, s.ms - s.onset_ms) for f, s in zip(firsts.tolist(), act)]

    def frac(a, b):
        return a / b if b else None

    return {
        "rest_onsets": n_on,
        "minutes_rest": minutes,
        "rest_onsets_per_min": frac(n_on, minutes),
        "rest_onsets_ci_per_min": [frac(lo, minutes), frac(hi, minutes)],
        "rest_travel_deg_per_min": frac(travel, minutes),
        "rest_false_starts": n_false_rest,
        "rest_false_starts_per_min": frac(n_false_rest, minutes),
        "wrong_starts": n_wrong,
        "wrong_starts_per_segment": frac(n_wrong, len(act)),
        "false_starts": n_false_rest + n_wrong,
        "false_starts_per_min": frac(n_false_rest + n_wrong, minutes_all),
        "active_segments": len(act),
        "wrong_first_segments": sum(wrong_first(s, rest) for s in act),
        "wrong_first": frac(sum(wrong_first(s, rest) for s in act), len(act)),
        "within_300ms": frac(int(np.sum(firsts <= 300.0)), len(act)),
        "within_500ms": frac(int(np.sum(firsts <= 500.0)), len(act)),
        "never_correct_segments": int(np.sum(np.isinf(firsts))),
        "median_time_to_correct_ms": None if math.isinf(med) else med,
        "within_300ms_from_cue": frac(int(np.sum(cue <= 300.0)), len(act)),
        "within_500ms_from_cue": frac(int(np.sum(cue <= 500.0)), len(act)),
        "median_time_to_correct_from_cue_ms": None if math.isinf(med_cue) else med_cue,
        "median_emg_onset_ms": float(np.median(onsets)) if act else None,
        "mean_time_to_correct_ms": float(np.mean(capped)) if act else None,
        "steady_correct": frac(steady_ok, steady_n),
        "steady_correct_from_cue": frac(cue_ok, cue_n),
        "window_accuracy": frac(n_ok, n_win),
        "windows": n_win,
    }


def speed_reference_q8(level_q4, rest_q4, class_q4, min_q8, max_q8):
    """The speed fraction (Q8) a contraction at `level_q4` asks for: linear from
    the user's rest level (0) to the class's typical level (256), clamped to
    min_q8..max_q8 (`device.hand.control.Speed`'s mapping, on a level measured
    over a whole segment)."""
    if class_q4 <= rest_q4:
        return 256
    q = 256.0 * (level_q4 - rest_q4) / (class_q4 - rest_q4)
    return float(min(max_q8, max(min_q8, q)))


def speed_error(segments, rest, levels, min_q8, max_q8):
    """Commanded speed against each active segment's contraction level.

    `levels` (rest Q4, level Q4 per class): the user's calibration (training).
    Per active segment with `speed_q8` / `level_q4` recorded: its contraction
    level is the mean of `level_q4` over the windows ending >= STEADY_MS into
    it (the held contraction of the test segment), its reference speed
    `speed_reference_q8` of that level; its commanded speed the mean
    `speed_q8` over those windows whose decision is the label. Returns a dict:
    speed_error (mean over segments of |commanded - reference|, as a fraction
    of the configured speed), speed_error_window (the same per window, pooled),
    speed_segments (segments scored), speed_reference_range (min, max
    reference fraction): None entries when nothing was scored."""
    if levels is None:
        return {"speed_error": None, "speed_error_window": None, "speed_segments": 0,
                "speed_reference_range": None}
    r0, lv = levels
    errs, werrs, refs = [], [], []
    for s in segments:
        if s.label == rest or s.speed_q8 is None or s.level_q4 is None:
            continue
        held = s.t_ms >= STEADY_MS
        ok = held & (s.dec == s.label)
        if not ok.any():
            continue
        ref = speed_reference_q8(float(np.mean(s.level_q4[held])), r0, lv[s.label], min_q8, max_q8)
        refs.append(ref / 256.0)
        errs.append(abs(float(np.mean(s.speed_q8[ok])) - ref) / 256.0)
        werrs += (np.abs(s.speed_q8[ok] - ref) / 256.0).tolist()
    return {"speed_error": float(np.mean(errs)) if errs else None,
            "speed_error_window": float(np.mean(werrs)) if werrs else None,
            "speed_segments": len(errs),
            "speed_reference_range": [min(refs), max(refs)] if refs else None}

