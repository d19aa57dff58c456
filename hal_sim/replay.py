"""Replay a recording as the world's EMG source.

Reads the trainer's format or the shared npz layout (`trainer.recording`).
The device's weights say what they need (channels, rate, ADC range); a
recording that does not match is refused with the mismatch named. Two
explicit adaptations are offered, nothing else: `channels` picks electrodes
(indices or names; by default the weights' ELECTRODES when the recording has
more channels than the weights) and `offset` adds a constant to every count (e.g. 2048 to
put AC-coupled signed data at the board's mid-rail). There is no resampling.

Ground truth is the recording's labels, matched to the model's classes by
name; samples whose class the model does not have are unscored (-1).
"""

import numpy as np


class ReplayError(ValueError):
    """The recording cannot be replayed into these weights (names file and field)."""


class ReplayEMG:
    """EMG source over a recording: `read(n)` -> int32 [n, C] counts."""

    def __init__(self, rec, class_names, channels=None, offset=0, fs=None, adc_min=None,
                 adc_max=None, n_channels=None):
        name = rec.name
        x = rec.emg
        if channels is not None:
            idx = []
            for c in channels:
                if isinstance(c, str) and not c.isdigit():
                    if c not in rec.channel_names:
                        raise ReplayError("%s: no channel %r (has %s)" % (name, c, ", ".join(rec.channel_names)))
                    idx.append(rec.channel_names.index(c))
                else:
                    i = int(c)
                    if not 0 <= i < rec.n_channels:
                        raise ReplayError("%s: channel index %d outside 0..%d" % (name, i, rec.n_channels - 1))
                    idx.append(i)
            x = x[:, idx]
            names = [rec.channel_names[i] for i in idx]
        else:
            names = list(rec.channel_names)
        if n_channels is not None and x.shape[1] != n_channels:
            raise ReplayError("%s: %d channels but the weights need %d (pick them with --replay-channels)"
                              % (name, x.shape[1], n_channels))
        if fs is not None and abs(rec.fs - fs) > 1e-6:
            raise ReplayError("%s: recorded at %g Hz but the weights need %g Hz (no resampling is done)"
                              % (name, rec.fs, fs))
        x = x.astype(np.int64) + int(offset)
        lo, hi = rec.adc_min + int(offset), rec.adc_max + int(offset)
        if adc_min is not None and adc_max is not None and (lo < adc_min or hi > adc_max):
            dlo, dhi = int(x.min()), int(x.max())
            if dlo < adc_min or dhi > adc_max:
                raise ReplayError(
                    "%s: counts %d..%d (ADC range %d..%d%s) but the weights need %d..%d%s"
                    % (name, dlo, dhi, lo, hi, ", offset %+d" % offset if offset else "",
                       adc_min, adc_max,
                       "; signed data: try --replay-offset %d" % ((adc_min + adc_max + 1) // 2)
                       if rec.adc_min < 0 and not offset else ""))
            lo, hi = adc_min, adc_max
        self.rec = rec
        self.x = x.astype(np.int32)
        self.fs = int(round(rec.fs))
        self.channels = self.x.shape[1]
        self.channel_names = tuple(names)
        self.adc_min = lo if adc_min is None else adc_min
        self.adc_max = hi if adc_max is None else adc_max
        self.class_names = tuple(class_names)
        lut = np.array([self.class_names.index(c) if c in self.class_names else -1
                        for c in rec.class_names] + [-1], dtype=np.int64)
        lab = rec.labels.astype(np.int64)
        self.truth = lut[np.where(lab < 0, len(rec.class_names), lab)]
        self.unmapped = sorted(set(rec.class_names[i] for i in np.unique(lab[lab >= 0])
                                   if rec.class_names[i] not in self.class_names))
        change = np.flatnonzero(np.diff(self.truth)) + 1
        self.transitions = [(0, int(self.truth[0]) if len(self.truth) else -1)] + \
            [(int(s), int(self.truth[s])) for s in change]
        self.subject = None
        self.scenario = None
        self.t = 0

    @property
    def samples(self):
        return len(self.x)

    @property
    def seconds(self):
        return len(self.x) / self.fs

    @property
    def gesture(self):
        return int(self.truth[min(self.t, len(self.truth) - 1)])

    def gesture_at(self, sample):
        return int(self.truth[min(max(sample, 0), len(self.truth) - 1)])

    def set_gesture(self, name):
        raise ReplayError("%s: a replayed recording cannot follow set_gesture(%r)" % (self.rec.name, name))

    def read(self, n):
        if self.t + n > len(self.x):
            raise ReplayError("%s: replay ran past the end (%d samples, asked for %d..%d)"
                              % (self.rec.name, len(self.x), self.t, self.t + n))
        out = self.x[self.t:self.t + n]
        self.t += n
        return out


def open_replay(path, model, channels=None, offset=0):
    """ReplayEMG of the file at `path` checked against `model` (device.model.Model)."""
    from host.recording import load_recording
    rec = load_recording(path)
    if channels is None and rec.n_channels != model.channels:
        el = tuple(getattr(model, "electrodes", ()))
        if len(el) == model.channels and el and max(el) < rec.n_channels:
            channels = list(el)          # the electrodes the weights were trained on
    return ReplayEMG(rec, model.class_names, channels=channels, offset=offset, fs=model.fs,
                     adc_min=model.adc_min, adc_max=model.adc_max, n_channels=model.channels)
