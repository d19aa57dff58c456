"""`trainer fit --board NAME`: fit for one board profile (`boards.profiles`).

Before the fit (`prepare`): the recordings must give what the board can run
(its EMG channel count through `--channels`, its ADC range); a recording
taken at another rate is resampled to the board's (`resample`, with a
warning line), into a temporary folder that `run_fit` then reads. Anything
the board could not run is refused with one line (FitError). After the fit
(`fits_text`): one line naming the boards the written module runs on.

Resampling: each contiguous piece (between lost samples and segment edges)
is low-pass filtered (windowed sinc, cutoff CUTOFF_FRACTION of the lower
rate's Nyquist frequency, unit gain at DC) and sampled at the new rate by
linear interpolation; counts are rounded and clipped to the ADC range,
labels are those of the nearest earlier sample.
"""

import os

import numpy as np

from boards import profiles
from host.recording import Recording, save_recording
from trainer import channels as chsel
from trainer.evaluate import FitError, load, log

CUTOFF_FRACTION = 0.9      # low-pass cutoff: this fraction of min(fs_in, fs_out) / 2
FIR_HALF_TAPS = 32         # the filter has 2 * FIR_HALF_TAPS + 1 taps (at the input rate)


def _lowpass(fs_in, fs_out):
    """FIR taps (float64, sum 1) for resampling fs_in -> fs_out."""
    fc = CUTOFF_FRACTION * 0.5 * min(fs_in, fs_out) / fs_in      # cycles per input sample
    n = np.arange(-FIR_HALF_TAPS, FIR_HALF_TAPS + 1)
    h = 2 * fc * np.sinc(2 * fc * n) * np.hamming(len(n))
    return h / h.sum()


def _pieces(rec):
    """[start, end) sample ranges without a lost sample or a segment edge inside."""
    cuts = {0, len(rec.labels)}
    sc = rec.sample_counter.astype(np.int64)
    cuts.update((np.flatnonzero(np.diff(sc) % (1 << 32) != 1) + 1).tolist())
    for s, n in zip(rec.segment_starts, rec.segment_lengths):
        cuts.update((int(s), int(s + n)))
    cuts = sorted(c for c in cuts if 0 <= c <= len(rec.labels))
    return [(a, b) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]


def resample(rec, fs_out):
    """`rec` (host.recording.Recording) at `fs_out` Hz (a new Recording)."""
    fs_in = float(rec.fs)
    ratio = fs_out / fs_in
    h = _lowpass(fs_in, fs_out)
    emg_parts, lab_parts, cnt_parts = [], [], []
    new_start = {}          # old piece start -> new piece start
    pos = 0
    for a, b in _pieces(rec):
        x = rec.emg[a:b].astype(np.float64)
        n_new = max(1, int(np.floor((b - a) * ratio)))
        t = np.arange(n_new) / ratio                         # in input samples from a
        pad = np.pad(x, ((FIR_HALF_TAPS, FIR_HALF_TAPS), (0, 0)), mode="edge")
        y = np.stack([np.convolve(pad[:, c], h, mode="valid") for c in range(x.shape[1])], axis=1)
        idx = np.arange(len(y))
        z = np.stack([np.interp(t, idx, y[:, c]) for c in range(y.shape[1])], axis=1)
        emg_parts.append(np.clip(np.rint(z), rec.adc_min, rec.adc_max).astype(np.int64))
        lab_parts.append(rec.labels[a + np.minimum(np.floor(t).astype(np.int64), b - a - 1)])
        c0 = int(np.floor(int(rec.sample_counter[a]) * ratio))
        cnt_parts.append((c0 + np.arange(n_new)) % (1 << 32))
        new_start[a] = pos
        pos += n_new
    ends = {a: new_start[a] + len(p) for (a, _), p in zip(_pieces(rec), lab_parts)}
    starts, lengths = [], []
    for s, n in zip(rec.segment_starts, rec.segment_lengths):
        s, e = int(s), int(s + n)
        inside = [a for a in new_start if s <= a < e]
        ns = new_start[min(inside)] if inside else 0
        ne = ends[max(inside)] if inside else 0
        starts.append(ns)
        lengths.append(ne - ns)
    counter = np.concatenate(cnt_parts)        # a piece starts after a gap: no window spans two
    extra = dict(rec.extra)
    extra["resampled"] = "from %g Hz to %g Hz by trainer fit --board" % (fs_in, fs_out)
    return Recording(np.concatenate(emg_parts), float(fs_out), np.concatenate(lab_parts),
                     segment_starts=starts, segment_lengths=lengths,
                     segment_repetition=rec.segment_repetition, channel_names=rec.channel_names,
                     class_names=rec.class_names, adc_min=rec.adc_min, adc_max=rec.adc_max,
                     gain=rec.gain, subject=rec.subject, session=rec.session,
                     sample_counter=counter, extra=extra)


def _check_channels(spec, recs, board, p):
    names = recs[0].channel_names
    try:
        cs = chsel.parse(spec, names)
    except ValueError as e:
        raise FitError(str(e)) from None
    k = cs.auto if cs.auto else len(cs.fixed)
    if k != p["channels"]:
        what = "all %d channels of the recordings" % k if (spec or "all").strip() == "all" else \
            "%d channels (--channels %s)" % (k, spec)
        hint = ("give --channels with %d of %s (e.g. %s) or --channels auto:%d"
                % (p["channels"], ",".join(names), ",".join(map(str, range(p["channels"]))), p["channels"])
                if len(names) > p["channels"] else "record with the board itself (trainer record)")
        raise FitError("--board %s reads %d EMG channels, the fit would use %s: %s"
                       % (board, p["channels"], what, hint))


def prepare(train, test, board, channels, tmpdir):
    """(train paths, test paths) for `run_fit` fitting board `board`; the
    recordings at another rate are resampled into `tmpdir` (a warning each).
    FitError when the board could not run any fit of these recordings."""
    try:
        p = profiles.get(board)
    except ValueError as e:
        raise FitError(str(e)) from None
    tr = load(train, "TRAIN")
    te = load(test, "TEST") if test else []
    _check_channels(channels, tr, board, p)
    if p["runtime"] != "sim":
        lo, hi = profiles.adc_range(board)
        for r in tr + te:
            if (r.adc_min, r.adc_max) != (lo, hi):
                raise FitError("--board %s gives ADC counts %d..%d, %s holds %d..%d: fit on recordings "
                               "made with the board (trainer record --port ...)"
                               % (board, lo, hi, r.path, r.adc_min, r.adc_max))
    fs = p["fs_hz"] if p["runtime"] != "sim" else None
    out = []
    for role, recs in (("train", tr), ("test", te)):
        paths = []
        for i, r in enumerate(recs):
            if fs is None or int(round(r.fs)) == fs:
                paths.append(r.path)
                continue
            log("warning: %s was recorded at %g Hz; resampled to %d Hz for --board %s (recordings "
                "made on the board itself fit best)" % (r.path, r.fs, fs, board))
            q = resample(r, fs)
            d = os.path.join(tmpdir, role)
            os.makedirs(d, exist_ok=True)
            dest = os.path.join(d, "%03d_%s" % (i, os.path.basename(r.path)))
            save_recording(dest, q)
            paths.append(dest)
        out.append(paths)
    return out[0], out[1]


def fits_text(out_path):
    """One line: the boards the weights module at `out_path` runs on."""
    from device import model as dmodel
    from trainer import export
    m = dmodel.load_model(export.load_weights_module(out_path))
    fits = profiles.fitting(m.fs, m.channels, m.adc_min, m.adc_max)
    others = [b for b in profiles.BOARDS if b not in fits]
    line = "runs on: %s" % (", ".join(fits) or "no board")
    if others:
        why = sorted({t for b in others for t in profiles.problems(b, m.fs, m.channels, m.adc_min, m.adc_max)})
        line += " (not %s: %s)" % (", ".join(others), "; ".join(why))
    return line, fits
