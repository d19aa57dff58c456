"""trainer.windows: windows by the device's definition, only inside constant-label runs."""

import numpy as np
import pytest

from device.ringbuf import RingBuffer
from host.recording import Recording
from trainer.windows import cut, cut_all, runs


def rec_from(labels, seg=None, counter=None, fs=1000.0, seed=0, channels=2):
    labels = np.asarray(labels, dtype=np.int8)
    rng = np.random.default_rng(seed)
    emg = rng.integers(0, 4096, size=(len(labels), channels)).astype(np.uint16)
    kw = {}
    if seg is not None:
        kw = {"segment_starts": [s for s, _ in seg], "segment_lengths": [n for _, n in seg],
              "segment_repetition": list(range(len(seg)))}
    return Recording(emg, fs, labels, sample_counter=counter, class_names=["a", "b", "c"], **kw)


def check_windows(rec, w, window):
    """Every window lies inside one segment and one constant label, with its label."""
    ends = rec.segment_starts + rec.segment_lengths
    gaps = set(rec.gaps().tolist())
    for s, lab, seg in zip(w.starts, w.labels, w.segment):
        assert rec.segment_starts[seg] <= s and s + window <= ends[seg]
        assert (rec.labels[s:s + window] == lab).all()
        assert not any(s < g < s + window for g in gaps)


def test_grid_counts_from_each_run_start():
    rec = rec_from([0] * 300 + [1] * 200)            # two runs -> two default segments
    w = cut(rec, 128, 64)
    assert w.starts.tolist() == [0, 64, 128, 300, 364]
    assert w.labels.tolist() == [0, 0, 0, 1, 1]
    assert w.segment.tolist() == [0, 0, 0, 1, 1]
    check_windows(rec, w, 128)


def test_label_change_inside_a_segment_splits_it_into_runs():
    labels = [0] * 150 + [1] * 150 + [2] * 100
    rec = rec_from(labels, seg=[(0, 400)])
    w = cut(rec, 64, 32)
    assert [r[:3] for r in runs(rec)] == [(0, 150, 0), (150, 300, 1), (300, 400, 2)]
    assert w.starts.tolist() == [0, 32, 64, 150, 182, 214, 300, 332]
    assert set(w.segment.tolist()) == {0}
    check_windows(rec, w, 64)


def test_windows_never_cross_segment_boundaries_or_gaps():
    labels = np.zeros(1000, dtype=np.int8)
    counter = np.r_[np.arange(500), np.arange(510, 1010)]
    rec = rec_from(labels, seg=[(0, 300), (300, 400), (700, 300)], counter=counter)
    w = cut(rec, 100, 50)
    check_windows(rec, w, 100)
    # segment 1 (300..700) is split at the gap at 500
    assert w.starts[w.segment == 1].tolist() == [300, 350, 400, 500, 550, 600]
    # samples outside segments are never used
    assert not ((w.starts < 700) & (w.starts + 100 > 700)).any()


def test_unlabelled_and_short_runs_are_counted_not_windowed():
    labels = [0] * 200 + [-1] * 77 + [1] * 50 + [2] * 200
    rec = rec_from(labels, seg=[(0, len(labels))])
    w = cut(rec, 128, 64)
    assert w.unlabelled_samples == 77
    assert w.short_runs == 1
    assert set(w.labels.tolist()) == {0, 2}
    check_windows(rec, w, 128)


def test_trim_keeps_a_subset_on_the_same_grid():
    rec = rec_from([0] * 2000 + [1] * 2000, fs=1000.0)
    full = cut(rec, 128, 64)
    trimmed = cut(rec, 128, 64, trim_ms=250.0)
    assert set(trimmed.starts.tolist()) < set(full.starts.tolist())
    assert trimmed.trimmed == len(full) - len(trimmed)
    for a, b in ((0, 2000), (2000, 4000)):
        s = trimmed.starts[(trimmed.starts >= a) & (trimmed.starts < b)]
        assert s.min() >= a + 250 and s.max() + 128 <= b - 250
    assert full.trimmed == 0


def test_same_windows_as_the_device_ring_buffer():
    """A recording with one run gives exactly the windows the device's ring hands out."""
    rec = rec_from(np.zeros(1000, dtype=np.int8), channels=3, seed=4)
    window, hop = 100, 30
    ring = RingBuffer(3, window, hop, 0, 4095)
    got = []
    for frame in rec.emg.tolist():
        ring.push_frame(frame)
        s = ring.next_window()
        if s >= 0:
            got.append([list(ring.buf[c * ring.stride + s: c * ring.stride + s + window])
                        for c in range(3)])
    w = cut(rec, window, hop)
    assert len(got) == len(w)
    for g, s in zip(got, w.starts):
        assert g == rec.emg[s:s + window].T.astype(int).tolist()


def test_cut_all_tags_recordings_and_rejects_bad_sizes():
    a, b = rec_from([0] * 300), rec_from([1] * 200, seed=1)
    w = cut_all([a, b], 128, 64)
    assert w.recording.tolist() == [0, 0, 0, 1, 1]
    assert w.labels.tolist() == [0, 0, 0, 1, 1]
    with pytest.raises(ValueError, match="window"):
        cut(a, 1, 1)
    with pytest.raises(ValueError, match="trim_ms"):
        cut(a, 128, 64, trim_ms=-1)
