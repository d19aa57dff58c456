"""Where the windows of a recording start, by the device's definition.

The device (`device.ringbuf`) classifies `window` samples every `hop` samples,
the first window ending when `window` samples have arrived. Offline, each
*run* is a maximal stretch of one segment with one label and no gap in the
sample counter; windows start at run_start, run_start + hop, ... and end inside
the run. So a window never straddles a label change, a segment boundary (the
shared data is concatenated there) or lost samples. Unlabelled samples (label
-1) and runs shorter than `window` yield no windows; `Windows` counts them.

Training may drop transition windows (`trim_ms`: windows overlapping the
first or last `trim_ms` of a run); evaluation uses every window (trim 0).
"""

import numpy as np

from host.recording import UNLABELLED


class Windows:
    """Windows of one or more recordings (arrays of equal length W):
    `starts` sample index of the first sample in its recording, `labels` class,
    `segment` segment index, `repetition` segment repetition, `recording`
    index into the recording list; plus counts of what produced no window."""

    def __init__(self, starts, labels, segment, repetition, recording, window, hop,
                 unlabelled_samples=0, short_runs=0, trimmed=0):
        self.starts = np.asarray(starts, dtype=np.int64)
        self.labels = np.asarray(labels, dtype=np.int64)
        self.segment = np.asarray(segment, dtype=np.int64)
        self.repetition = np.asarray(repetition, dtype=np.int64)
        self.recording = np.asarray(recording, dtype=np.int64)
        self.window = window
        self.hop = hop
        self.unlabelled_samples = unlabelled_samples
        self.short_runs = short_runs
        self.trimmed = trimmed

    def __len__(self):
        return len(self.starts)

    def select(self, mask):
        """The windows where `mask` is true (counts are kept)."""
        return Windows(self.starts[mask], self.labels[mask], self.segment[mask],
                       self.repetition[mask], self.recording[mask], self.window, self.hop,
                       self.unlabelled_samples, self.short_runs, self.trimmed)


def runs(rec):
    """(start, end, label, segment) of every run of `rec` (end exclusive), labelled or not."""
    gaps = rec.gaps()
    out = []
    for i, (s, n) in enumerate(zip(rec.segment_starts.tolist(), rec.segment_lengths.tolist())):
        lab = rec.labels[s:s + n].astype(np.int64)
        cuts = set((np.flatnonzero(np.diff(lab)) + 1 + s).tolist())
        cuts.update(g for g in gaps.tolist() if s < g < s + n)
        edges = [s] + sorted(cuts) + [s + n]
        for a, b in zip(edges[:-1], edges[1:]):
            out.append((a, b, int(rec.labels[a]), i))
    return out


def cut(rec, window, hop, trim_ms=0.0, index=0):
    """Windows of recording `rec` (`window`, `hop` in samples; `trim_ms` drops
    windows overlapping the first/last trim_ms of each run; `index` is stored
    as the recording index)."""
    if window < 2 or hop < 1:
        raise ValueError("window must be >= 2 and hop >= 1 samples, got %r/%r" % (window, hop))
    if trim_ms < 0:
        raise ValueError("trim_ms must be >= 0, got %r" % trim_ms)
    trim = int(round(trim_ms * rec.fs / 1000.0))
    parts = ([], [], [], [])
    unlabelled = short = trimmed = 0
    for a, b, lab, seg in runs(rec):
        if lab == UNLABELLED:
            unlabelled += b - a
            continue
        if b - a < window:
            short += 1
            continue
        st = np.arange(a, b - window + 1, hop, dtype=np.int64)
        if trim:
            keep = (st >= a + trim) & (st + window <= b - trim)
            trimmed += int((~keep).sum())
            st = st[keep]
        parts[0].append(st)
        parts[1].append(np.full(len(st), lab, dtype=np.int64))
        parts[2].append(np.full(len(st), seg, dtype=np.int64))
        parts[3].append(np.full(len(st), rec.segment_repetition[seg], dtype=np.int64))
    cat = [np.concatenate(p) if p else np.zeros(0, dtype=np.int64) for p in parts]
    return Windows(cat[0], cat[1], cat[2], cat[3], np.full(len(cat[0]), index, dtype=np.int64),
                   window, hop, unlabelled, short, trimmed)


def cut_all(recs, window, hop, trim_ms=0.0):
    """Windows of every recording in `recs`, concatenated (recording = list index)."""
    ws = [cut(r, window, hop, trim_ms, i) for i, r in enumerate(recs)]
    if not ws:
        return Windows([], [], [], [], [], window, hop)
    return Windows(np.concatenate([w.starts for w in ws]), np.concatenate([w.labels for w in ws]),
                   np.concatenate([w.segment for w in ws]),
                   np.concatenate([w.repetition for w in ws]),
                   np.concatenate([w.recording for w in ws]), window, hop,
                   sum(w.unlabelled_samples for w in ws), sum(w.short_runs for w in ws),
                   sum(w.trimmed for w in ws))
