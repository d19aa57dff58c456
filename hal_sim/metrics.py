"""Scoring a run against the script: decision accuracy and onset delay.

Per processed window the log holds the sample index `t` at which the
decision was available and the true (scripted) gesture at that instant.

- decision accuracy: fraction of windows whose smoothed decision equals the
  scripted gesture, excluding windows within SETTLE_MS after each change of
  the scripted gesture (the hand cannot know a change before the EMG shows
  it); `accuracy_all` counts every window. Windows whose truth is unscorable
  (-1, e.g. a replayed class the model does not have) never count.
- onset delay: for every change to a non-rest gesture, milliseconds from the
  change until the first window whose decision equals the new gesture, if
  that happens before the next change; otherwise the onset is "missed".
  The median is over detected onsets; missed ones are reported separately.
- false movements: decisions that start a movement (change to a non-rest
  class) other than the scripted gesture, per minute of the run.
"""

import numpy as np

SETTLE_MS = 300.0


def settled_mask(t, transitions, fs, settle_ms=SETTLE_MS):
    """Boolean [W]: window at sample t[i] is more than settle_ms after the
    latest transition (t = 0 is not a transition)."""
    t = np.asarray(t)
    ok = np.ones(len(t), dtype=bool)
    settle = settle_ms * 1e-3 * fs
    for s, _ in transitions:
        if s == 0:
            continue
        ok &= ~((t >= s) & (t < s + settle))
    return ok


def accuracy(t, truth, decision, transitions, fs, settle_ms=SETTLE_MS):
    """(accuracy over settled windows, accuracy over all windows, n settled, n all)."""
    truth = np.asarray(truth)
    decision = np.asarray(decision)
    scorable = truth >= 0
    hit = (truth == decision) & scorable
    ok = settled_mask(t, transitions, fs, settle_ms) & scorable
    n_ok, n_all = int(ok.sum()), int(scorable.sum())
    acc = float(hit[ok].sum() / n_ok) if n_ok else float("nan")
    acc_all = float(hit[scorable].sum() / n_all) if n_all else float("nan")
    return acc, acc_all, n_ok, n_all


def onset_delays(t, decision, transitions, fs, rest=0, end=None):
    """[(onset sample, class, delay ms or None if missed)] for every change to
    a non-rest gesture (changes after `end` samples, or too close to it to
    be scored, are left out)."""
    t = np.asarray(t)
    decision = np.asarray(decision)
    out = []
    for k, (s, g) in enumerate(transitions):
        if g == rest or g < 0:
            continue
        if k == 0 and s == 0:
            continue                           # a run that starts in a gesture has no onset
        nxt = transitions[k + 1][0] if k + 1 < len(transitions) else (end if end is not None else np.inf)
        if end is not None and s >= end:
            continue
        sel = np.flatnonzero((t >= s) & (t < nxt) & (decision == g))
        if len(sel):
            out.append((s, g, float((t[sel[0]] - s) * 1000.0 / fs)))
        else:
            out.append((s, g, None))
    return out


def median_delay(delays):
    d = [x for _, _, x in delays if x is not None]
    return float(np.median(d)) if d else float("nan")


def false_onsets(truth, decision, rest=0):
    """Number of windows where the decision changes to a movement that is not
    the scripted gesture (the hand starts an unintended movement)."""
    truth = np.asarray(truth)
    decision = np.asarray(decision)
    if len(decision) == 0:
        return 0
    prev = np.concatenate(([rest], decision[:-1]))
    return int(np.sum((decision != rest) & (decision != prev) & (decision != truth) & (truth >= 0)))
