"""Scripted sessions: which gesture the simulated user makes when.

A `Scenario` is a list of (gesture, seconds) steps played back to back from
t = 0. `gesture_at(sample)` is the ground truth the simulator's EMG follows and
the metrics score against. Steps may be given as text: "rest:1.5,grasp:2".
"""

import numpy as np

from device import config

CLASS_NAMES = config.CLASS_NAMES

# the default session: every gesture at least twice, direct and via rest
DEFAULT_STEPS = (
    ("rest", 1.5), ("grasp", 2.5), ("rest", 1.5), ("open", 2.0), ("wrist_cw", 1.5),
    ("rest", 1.5), ("wrist_ccw", 1.5), ("rest", 1.5), ("grasp", 1.0), ("rest", 1.2),
    ("open", 1.5), ("wrist_ccw", 1.2), ("rest", 1.2), ("wrist_cw", 1.2), ("rest", 1.2),
    ("grasp", 2.0), ("rest", 1.5),
)


class Scenario:
    """Gesture steps [(name, seconds), ...] at `fs` samples per second."""

    def __init__(self, steps=DEFAULT_STEPS, fs=config.FS_HZ, class_names=CLASS_NAMES):
        self.class_names = tuple(class_names)
        self.fs = int(fs)
        steps = list(steps)
        if not steps:
            raise ValueError("scenario has no steps")
        names, secs = [], []
        for i, step in enumerate(steps):
            try:
                name, seconds = step
                seconds = float(seconds)
            except (TypeError, ValueError):
                raise ValueError("scenario step %d: expected (gesture, seconds), got %r" % (i, step)) from None
            if name not in self.class_names:
                raise ValueError("scenario step %d: unknown gesture %r (known: %s)"
                                 % (i, name, ", ".join(self.class_names)))
            if not seconds > 0:
                raise ValueError("scenario step %d (%s): seconds must be > 0, got %r" % (i, name, seconds))
            names.append(name)
            secs.append(seconds)
        self.steps = tuple(zip(names, secs))
        ends = np.round(np.cumsum(secs) * self.fs).astype(np.int64)
        self.starts = np.concatenate(([0], ends[:-1]))      # first sample of each step
        self.ends = ends                                     # one past the last sample
        self.indices = np.array([self.class_names.index(n) for n in names], dtype=np.int64)
        if np.any(self.ends <= self.starts):
            raise ValueError("scenario has a step shorter than one sample at %d Hz" % self.fs)

    @classmethod
    def parse(cls, text, fs=config.FS_HZ):
        """Steps from "rest:1.5,grasp:2,..." (comma or whitespace separated)."""
        steps = []
        for tok in text.replace(",", " ").split():
            name, sep, sec = tok.partition(":")
            if not sep:
                raise ValueError("scenario step %r: expected gesture:seconds" % tok)
            try:
                steps.append((name, float(sec)))
            except ValueError:
                raise ValueError("scenario step %r: seconds %r is not a number" % (tok, sec)) from None
        return cls(steps, fs=fs)

    @property
    def samples(self):
        return int(self.ends[-1])

    @property
    def seconds(self):
        return self.samples / self.fs

    def fitted(self, seconds):
        """This script repeated (or cut) to last exactly `seconds`."""
        if not seconds > 0:
            raise ValueError("seconds must be > 0, got %r" % (seconds,))
        steps, total = [], 0.0
        while total < seconds - 1e-9:
            for name, sec in self.steps:
                sec = min(sec, seconds - total)
                if sec <= 1e-9:
                    break
                steps.append((name, sec))
                total += sec
        return Scenario(steps, fs=self.fs, class_names=self.class_names)

    def step_at(self, sample):
        """Index of the step that holds `sample` (the last step beyond the end)."""
        i = int(np.searchsorted(self.ends, sample, side="right"))
        return min(i, len(self.steps) - 1)

    def gesture_at(self, sample):
        """Class index of the scripted gesture at `sample` (scalar or array)."""
        i = np.minimum(np.searchsorted(self.ends, sample, side="right"), len(self.steps) - 1)
        return self.indices[i] if np.ndim(sample) else int(self.indices[i])

    def next_boundary(self, sample):
        """First step start > `sample`, or None after the last one."""
        i = int(np.searchsorted(self.starts, sample, side="right"))
        return int(self.starts[i]) if i < len(self.starts) else None

    def onsets(self):
        """[(sample, class index)] of every step whose gesture differs from the
        step before (t = 0 counts if it is not rest)."""
        out, prev = [], config.REST
        for s, g in zip(self.starts.tolist(), self.indices.tolist()):
            if g != prev:
                out.append((s, g))
            prev = g
        return out

    def describe(self):
        return ", ".join("%s %.1fs" % s for s in self.steps)
