"""Training labels that follow the user's muscles, not the prompt.

A cued recording labels a movement segment from the prompt on, but the
muscles start after the user's reaction: the windows before the EMG onset
hold rest EMG under a movement's label. `from_emg_onset` gives them the rest
label. The onset is the one rule of `trainer.online` (`mark_onsets`: the first
window whose mean activity rises ONSET_FRACTION of the way from the user's rest
level, the median of the rest windows, to the segment's held level); the
windows that end before that window ends are the pre-onset ones. A segment
that starts above the mark (a direct change from another gesture, a
segment's second half) keeps every label.
"""

import numpy as np

from trainer import calibrate, online


def from_emg_onset(recs, win, chs, window, rest):
    """Labels [W] of the windows `win` of `recs` (channels `chs`, `window`
    samples) with every movement window before its segment's EMG onset set
    to `rest` (class index). No rest windows: the labels unchanged."""
    labels = np.array(win.labels, dtype=np.int64)
    level = calibrate.activity(recs, win, chs, window).mean(axis=1)
    segs, members = [], []
    for i, r in enumerate(recs):
        on_rec = win.recording == i
        for seg in np.unique(win.segment[on_rec]).tolist():
            idx = np.nonzero(on_rec & (win.segment == seg))[0]
            t_ms = 1000.0 * (win.starts[idx] + window - int(r.segment_starts[seg])) / r.fs
            segs.append(online.Segment(int(labels[idx[0]]), 1000.0 * int(r.segment_lengths[seg]) / r.fs,
                                       t_ms, labels[idx], labels[idx], level_q4=level[idx]))
            members.append(idx)
    window_ms = 1000.0 * window / recs[0].fs if recs else 0.0     # the recordings share one rate
    if online.mark_onsets(segs, rest, window_ms) is None:
        return labels
    for s, idx in zip(segs, members):
        if s.label != rest:
            labels[idx[s.t_ms < s.onset_ms + window_ms]] = rest
    return labels
