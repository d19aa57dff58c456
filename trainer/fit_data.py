"""The fit's data steps: TRAIN/TEST recordings -> the training set.

`load_inputs` reads the recordings and checks that they agree; `cut_training`
cuts the training windows by the device's definition (dropping windows within
`trim_ms` of a run's start and `trim_end_ms` of its end), fits the feature
parameters on them and groups them for validation; `choose_channels` keeps
the channels asked for (or chooses them, auto:K) and computes the transformed
features u [W, F]; `normaliser` / `normalise` turn u into the network's z; `with_onset_labels`
adds the labels the model is fitted to.
"""

import dataclasses
from dataclasses import dataclass

import numpy as np

from device import config, hand_config
from trainer import channels as chsel
from trainer import features, onset_labels, windows
from trainer.evaluate import FitError, common_format, common_gain, extract, gain_mismatch, load, log

Z_MAX = config.Z_CLAMP / config.Z_ONE   # the device clamps normalised inputs here
STD_FLOOR = (1 << 20) / 32767.0         # smallest std the device's MUL (int16, Q20/std) holds


def normaliser(u):
    """(mean, std) of transformed features u [W, F]; std floored at STD_FLOOR."""
    u = np.asarray(u, dtype=np.float64)
    return u.mean(axis=0), np.maximum(u.std(axis=0), STD_FLOOR)


def normalise(u, mean, std):
    """z = (u - mean) / std clamped to the device's Q12 input range."""
    return np.clip((np.asarray(u, dtype=np.float64) - mean) / std, -Z_MAX, Z_MAX)


@dataclass
class Inputs:
    """The recordings of one fit and what they share."""
    train: list                 # TRAIN Recordings
    test: list                  # TEST Recordings (may be empty)
    ref: object                 # the first recording: the format all share (fs Hz, ADC range, names)
    gain: float                 # TRAIN's front-end gain (V/V, 0 = unknown)
    spec: chsel.ChannelSpec     # the channels asked for


def load_inputs(train, test=(), channels="all"):
    """`Inputs` of the TRAIN and TEST paths; FitError if they cannot be read,
    disagree on channels, rate, ADC range or classes, or `channels` names no
    channel of theirs."""
    tr = load(train, "TRAIN")
    te = load(test, "TEST") if test else []
    ref = common_format(tr + te)
    gain = common_gain(tr)
    gain_mismatch(te, gain, "the TRAIN recordings")
    try:
        spec = chsel.parse(channels, ref.channel_names)
    except ValueError as e:
        raise FitError(str(e)) from None
    for r in tr + te:
        log("  " + r.describe())
    return Inputs(tr, te, ref, gain, spec)


@dataclass
class TrainSet:
    """The training windows, how they were cut, and their features."""
    recs: list                  # the recordings the windows come from
    ref: object                 # their format (fs Hz, ADC range, class and channel names)
    window: int                 # samples
    hop: int                    # samples
    trim_ms: float              # dropped at a run's start (ms)
    trim_end_ms: float          # dropped at a run's end (ms)
    feature_set: str
    transform: str
    win: windows.Windows        # the training windows
    chs: list                   # channels read (indices into the recordings)
    params: tuple               # feature parameters of `chs`
    u: np.ndarray = None        # transformed integer features [W, len(chs) * per channel] (log2: Q8)
    groups: np.ndarray = None   # validation group of every window (None: no split)
    group_kind: str = None      # what a group is: "repetition" or "recording"
    selection: dict = None      # how auto:K chose the channels (None: fixed)
    y_model: np.ndarray = None  # the labels the model is fitted to (None: y; `with_onset_labels`)

    @property
    def y(self):
        """Class index of every training window (the prompt's)."""
        return self.win.labels

    @property
    def fit_y(self):
        """The labels the network or LDA is fitted to: `y_model`, else `y`."""
        return self.y if self.y_model is None else self.y_model

    @property
    def class_names(self):
        return list(self.ref.class_names)

    @property
    def n_folds(self):
        return len(np.unique(self.groups))

    def features(self, recs, win):
        """Integer features [W, len(chs) * per channel] of windows `win` of `recs`."""
        return extract(recs, win, self.chs, self.window, self.feature_set, self.params,
                       self.ref.adc_min, self.ref.adc_max)

    def with_u(self):
        """This set with u = the transformed features of its windows."""
        return dataclasses.replace(self, u=features.transform(self.features(self.recs, self.win),
                                                              self.transform))


def with_onset_labels(ts):
    """`ts` with y_model: its movement windows before the user's EMG onset
    called rest (`trainer.onset_labels.from_emg_onset`); unchanged without a
    rest class. Only the model is fitted to them: the calibration, the signal
    limits and every score keep the prompt's labels (`y`)."""
    if hand_config.REST_NAME not in ts.class_names:
        return ts
    return dataclasses.replace(ts, y_model=onset_labels.from_emg_onset(
        ts.recs, ts.win, ts.chs, ts.window, ts.class_names.index(hand_config.REST_NAME)))


def cut_windows(recs, window, hop, trim_ms, trim_end_ms):
    """The training windows of `recs`; FitError if there are none."""
    win = windows.cut_all(recs, window, hop, trim_ms, trim_end_ms)
    if len(win) == 0:
        raise FitError("the TRAIN recordings give no windows of %d samples" % window)
    return win


def validation_groups(win, recs):
    """Group id of every training window for validation, and a description:
    its repetition if every recording has two or more; else its recording
    (session) if there are several; FitError if neither."""
    if len(win) == 0:
        raise FitError("the TRAIN recordings give no windows")
    if all(len(np.unique(win.repetition[win.recording == i])) >= 2 for i in range(len(recs))):
        return win.repetition.copy(), "repetition"
    if len(recs) >= 2:
        return win.recording.copy(), "recording"
    raise FitError("cannot make a validation split: %s has a single repetition; record at "
                   "least two repetitions or give several TRAIN recordings (or, with fixed "
                   "--channels, use --validation none)" % recs[0].path)


def cut_training(inputs, window, hop, trim_ms, trim_end_ms, feature_set, transform, split):
    """The `TrainSet` of every channel of `inputs.train` (u not computed yet):
    windows, feature parameters fitted on them (fd8 chooses its bins here), and
    validation groups if `split` or the channels are to be chosen."""
    recs, ref = inputs.train, inputs.ref
    win = cut_windows(recs, window, hop, trim_ms, trim_end_ms)
    params = features.fit_params(feature_set, [(r.emg, win.starts[win.recording == i])
                                               for i, r in enumerate(recs)],
                                 window, ref.adc_min, ref.adc_max)
    groups, group_kind = (None, None)
    if split or inputs.spec.auto:
        groups, group_kind = validation_groups(win, recs)
    log("windows: %d train, %d trimmed at run edges (%g ms start, %g ms end), %d runs shorter "
        "than the window, %d unlabelled samples" % (len(win), win.trimmed, trim_ms, trim_end_ms,
                                                    win.short_runs, win.unlabelled_samples))
    return TrainSet(recs, ref, window, hop, trim_ms, trim_end_ms, feature_set, transform, win,
                    list(range(ref.n_channels)), params, groups=groups, group_kind=group_kind)


def choose_channels(ts, spec):
    """`ts` (every channel) narrowed to the channels of `spec`, with u: fixed
    channels as given; auto:K by greedy forward selection (LDA accuracy, leave
    one validation group out, `trainer.channels.greedy`)."""
    per = config.FEATURES_PER_CHANNEL[ts.feature_set]
    if not spec.auto:
        chs = list(spec.fixed)
        return dataclasses.replace(ts, chs=chs, params=features.subset_params(
            ts.feature_set, ts.params, chs)).with_u()
    u_all = ts.with_u().u
    chs, steps = chsel.greedy(u_all, per, ts.y, ts.groups, spec.auto, len(ts.class_names))
    names = ts.ref.channel_names
    selection = {"method": "greedy forward selection, LDA accuracy, leave one %s out" % ts.group_kind,
                 "steps": [{"channel": c, "name": names[c], "val_accuracy": a} for c, a in steps]}
    log("channels auto:%d -> %s (%s)" % (spec.auto, ",".join(map(str, chs)), ", ".join(
        "+%d %.1f%%" % (c, 100 * a) for c, a in steps)))
    return dataclasses.replace(ts, chs=chs, params=features.subset_params(ts.feature_set, ts.params, chs),
                               u=u_all[:, chsel.columns(chs, per)], selection=selection)
