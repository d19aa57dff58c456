"""EMG recordings on disk: the project's own format and the shared npz layout.

A recording is one compressed `.npz` (`numpy.savez_compressed`, no pickles).
Format "myohand-recording", version 1 (keys; n samples, C channels, S segments):

| key                | dtype / shape        | meaning                                        |
|--------------------|----------------------|------------------------------------------------|
| format             | str                  | "myohand-recording"                            |
| format_version     | int64 scalar         | 1                                              |
| emg                | int16 or uint16 [n,C]| raw ADC counts exactly as sampled (no scaling) |
| fs                 | float64 scalar       | samples per second per channel (Hz)            |
| channel_names      | str [C]              | electrode names, e.g. "flexor"                 |
| adc_bits           | int64 scalar         | ADC resolution (bits)                          |
| adc_min, adc_max   | int64 scalar         | inclusive range of the counts in `emg`         |
| gain               | float64 scalar       | front-end voltage gain (V/V); 0 = unknown      |
| labels             | int8 [n]             | gesture per sample: 0..K-1, -1 = unlabelled    |
| class_names        | str [K]              | gesture names, index = label                   |
| segment_starts     | int64 [S]            | first sample of each segment                   |
| segment_lengths    | int64 [S]            | samples per segment (> 0)                      |
| segment_repetition | int64 [S]            | repetition (cycle) index of each segment, >= 0 |
| subject, session   | str                  | who and which donning/day                      |
| sample_counter     | uint32 [n]           | acquisition counter, +1 per sample (wraps at   |
|                    |                      | 2**32); any other step marks a gap             |
| notes, created, source | str (optional)   | free text, ISO 8601 time, origin               |

Segments are in recording order, inside the recording and non-overlapping;
samples outside every segment are never windowed. A segment may hold several
labels (windows are cut per constant-label run, see `trainer.windows`).

The shared layout (`../shared/datasets/3dc`, no `format` key) loads too: it
needs `emg` (int16/uint16), `labels`, `fs`, `segment_starts`,
`segment_lengths`; `segment_repetition`, `repetition` (per sample, checked
against the segments), `channel_names`, `class_names`, `subject`, `session`
are used when present, any other key is kept in `Recording.extra`. Its counts
carry no ADC range, so int16 data gets -32768..32767 (uint16: 0..65535).

Every problem (missing or unexpected key, wrong dtype or shape, label outside
the classes, segments overlapping or out of bounds, truncated zip) raises
`RecordingError` naming the file and the problem; nothing is dropped or padded.
"""

import os
import zipfile
import zlib

import numpy as np

from device import config
from host.files import atomic_open

FORMAT = "myohand-recording"
FORMAT_VERSION = 1
UNLABELLED = -1                 # label of samples that belong to no gesture
COUNTER_MOD = 1 << 32           # sample_counter wraps here

REQUIRED_KEYS = ("format", "format_version", "emg", "fs", "channel_names", "adc_bits",
                 "adc_min", "adc_max", "gain", "labels", "class_names", "segment_starts",
                 "segment_lengths", "segment_repetition", "subject", "session",
                 "sample_counter")
OPTIONAL_KEYS = ("notes", "created", "source")
SHARED_REQUIRED = ("emg", "labels", "fs", "segment_starts", "segment_lengths")
SHARED_USED = ("segment_repetition", "repetition", "channel_names", "class_names",
               "subject", "session")


class RecordingError(ValueError):
    """A recording file (or in-memory recording) is unreadable or inconsistent."""

    def __init__(self, path, problem):
        self.path = path
        self.problem = problem
        super().__init__("%s: %s" % (path if path is not None else "<recording>", problem))


def _label_runs(labels):
    """(starts, lengths, values) of maximal runs of equal values in `labels`."""
    n = len(labels)
    if n == 0:
        z = np.zeros(0, dtype=np.int64)
        return z, z, z
    change = np.flatnonzero(np.diff(labels.astype(np.int64))) + 1
    starts = np.concatenate(([0], change)).astype(np.int64)
    lengths = np.diff(np.concatenate((starts, [n]))).astype(np.int64)
    return starts, lengths, labels[starts].astype(np.int64)


class Recording:
    """Raw EMG counts with labels and segments (see the module docstring).

    `emg` is any integer array [n, C] of counts within adc_min..adc_max
    (stored as int16 if adc_min < 0 else uint16); `fs` in Hz; `labels` [n]
    per sample. Defaults: segments = runs of constant label >= 0, repetition
    = how many earlier segments had the same label, ADC range = the board's
    (device.config, 12-bit) unless `emg` is int16 (then the full int16 range),
    sample_counter = 0, 1, 2, ...
    """

    def __init__(self, emg, fs, labels, segment_starts=None, segment_lengths=None,
                 segment_repetition=None, channel_names=None, class_names=None,
                 adc_bits=None, adc_min=None, adc_max=None, gain=0.0, subject="",
                 session="", sample_counter=None, path=None, extra=None):
        self.path = None if path is None else os.fspath(path)
        emg = np.asarray(emg)
        if emg.ndim != 2 or emg.shape[1] < 1:
            self._fail("emg must be a 2-D array [samples, channels], got shape %s" % (emg.shape,))
        if emg.dtype.kind not in "iu":
            self._fail("emg must hold integer ADC counts, got dtype %s" % emg.dtype)
        if adc_min is None or adc_max is None:
            if emg.dtype == np.int16:
                dmin, dmax = -32768, 32767
            elif emg.dtype == np.uint16 and adc_bits == 16:
                dmin, dmax = 0, 65535
            else:
                dmin, dmax = config.ADC_MIN, config.ADC_MAX
            adc_min = dmin if adc_min is None else adc_min
            adc_max = dmax if adc_max is None else adc_max
        self.adc_min = int(adc_min)
        self.adc_max = int(adc_max)
        if adc_bits is None:
            adc_bits = max(1, (self.adc_max - self.adc_min).bit_length())
        self.adc_bits = int(adc_bits)
        if emg.size:
            lo, hi = int(emg.min()), int(emg.max())
            if lo < self.adc_min or hi > self.adc_max:
                self._fail("emg counts %d..%d outside the ADC range %d..%d"
                           % (lo, hi, self.adc_min, self.adc_max))
        store = np.int16 if self.adc_min < 0 else np.uint16
        info = np.iinfo(store)
        if self.adc_min < info.min or self.adc_max > info.max:
            self._fail("ADC range %d..%d does not fit %s" % (self.adc_min, self.adc_max,
                                                              np.dtype(store).name))
        self.emg = emg if emg.dtype == store else emg.astype(store)
        n, nch = self.emg.shape
        self.fs = float(fs)
        labels = np.asarray(labels)
        if labels.shape != (n,):
            self._fail("labels must have shape (%d,) (one per emg sample), got %s" % (n, labels.shape))
        if labels.dtype.kind not in "iu":
            self._fail("labels must be integers, got dtype %s" % labels.dtype)
        if n and (int(labels.min()) < -128 or int(labels.max()) > 127):
            self._fail("labels %d..%d do not fit int8" % (int(labels.min()), int(labels.max())))
        self.labels = labels.astype(np.int8)
        self.class_names = tuple(str(c) for c in (config.CLASS_NAMES if class_names is None
                                                  else class_names))
        self.channel_names = tuple(str(c) for c in (["ch%d" % i for i in range(nch)]
                                                    if channel_names is None else channel_names))
        if segment_starts is None and segment_lengths is None:
            s, l, v = _label_runs(self.labels)
            keep = v != UNLABELLED
            segment_starts, segment_lengths = s[keep], l[keep]
            if segment_repetition is None:
                seen = {}
                reps = []
                for lab in v[keep]:
                    reps.append(seen.get(int(lab), 0))
                    seen[int(lab)] = reps[-1] + 1
                segment_repetition = reps
        elif segment_starts is None or segment_lengths is None:
            self._fail("give both segment_starts and segment_lengths or neither")
        self.segment_starts = self._int_vector(segment_starts, "segment_starts")
        self.segment_lengths = self._int_vector(segment_lengths, "segment_lengths")
        if segment_repetition is None:
            segment_repetition = np.zeros(len(self.segment_starts), dtype=np.int64)
        self.segment_repetition = self._int_vector(segment_repetition, "segment_repetition")
        self.gain = float(gain)
        self.subject = str(subject)
        self.session = str(session)
        if sample_counter is None:
            sample_counter = np.arange(n, dtype=np.int64) % COUNTER_MOD
        sc = np.asarray(sample_counter)
        if sc.shape != (n,) or sc.dtype.kind not in "iu":
            self._fail("sample_counter must be integers of shape (%d,), got %s %s"
                       % (n, sc.dtype, sc.shape))
        if n and (int(sc.min()) < 0 or int(sc.max()) >= COUNTER_MOD):
            self._fail("sample_counter values must be 0..2**32-1")
        self.sample_counter = sc.astype(np.uint32)
        self.extra = dict(extra or {})
        self.validate()

    # --- checks ---
    def _fail(self, problem):
        raise RecordingError(self.path, problem)

    def _int_vector(self, v, name):
        a = np.asarray(v)
        if a.ndim != 1 or (a.size and a.dtype.kind not in "iu"):
            self._fail("%s must be a 1-D integer array, got %s %s" % (name, a.dtype, a.shape))
        return a.astype(np.int64)

    def validate(self):
        """Raise RecordingError unless every field is consistent."""
        n, nch = self.emg.shape
        if not (np.isfinite(self.fs) and self.fs > 0):
            self._fail("fs must be a positive number of Hz, got %r" % self.fs)
        if not 1 <= self.adc_bits <= 16:
            self._fail("adc_bits must be 1..16, got %d" % self.adc_bits)
        if not self.adc_min < self.adc_max:
            self._fail("adc_min %d must be below adc_max %d" % (self.adc_min, self.adc_max))
        if self.adc_max - self.adc_min > (1 << self.adc_bits) - 1:
            self._fail("ADC range %d..%d is wider than %d bits"
                       % (self.adc_min, self.adc_max, self.adc_bits))
        if not (np.isfinite(self.gain) and self.gain >= 0):
            self._fail("gain must be >= 0 (0 = unknown), got %r" % self.gain)
        if len(self.channel_names) != nch:
            self._fail("%d channel_names for %d emg channels" % (len(self.channel_names), nch))
        if len(set(self.channel_names)) != nch:
            self._fail("channel_names are not unique: %s" % (list(self.channel_names),))
        k = len(self.class_names)
        if k < 1:
            self._fail("class_names is empty")
        if n:
            lo, hi = int(self.labels.min()), int(self.labels.max())
            if lo < UNLABELLED or hi >= k:
                bad = self.labels[(self.labels < UNLABELLED) | (self.labels >= k)]
                where = int(np.flatnonzero((self.labels < UNLABELLED) | (self.labels >= k))[0])
                self._fail("label %d at sample %d outside 0..%d (%d class_names; -1 = unlabelled)"
                           % (int(bad[0]), where, k - 1, k))
        s, l, r = self.segment_starts, self.segment_lengths, self.segment_repetition
        if not len(s) == len(l) == len(r):
            self._fail("segment_starts, segment_lengths, segment_repetition have lengths %d, %d, %d"
                       % (len(s), len(l), len(r)))
        for i in range(len(s)):
            if l[i] < 1:
                self._fail("segment %d has length %d (must be > 0)" % (i, l[i]))
            if s[i] < 0 or s[i] + l[i] > n:
                self._fail("segment %d (samples %d..%d) outside the recording (0..%d)"
                           % (i, s[i], s[i] + l[i], n))
            if i and s[i] < s[i - 1] + l[i - 1]:
                self._fail("segment %d starts at %d, before segment %d ends (%d): segments must be "
                           "in recording order and must not overlap"
                           % (i, s[i], i - 1, s[i - 1] + l[i - 1]))
            if r[i] < 0:
                self._fail("segment %d has repetition %d (must be >= 0)" % (i, r[i]))

    # --- views ---
    @property
    def n_samples(self):
        return self.emg.shape[0]

    @property
    def n_channels(self):
        return self.emg.shape[1]

    @property
    def name(self):
        return os.path.basename(self.path) if self.path else "<recording>"

    def gaps(self):
        """Sample indices i where sample_counter[i] != sample_counter[i-1] + 1 (mod 2**32):
        samples were lost (or the stream restarted) between i-1 and i."""
        sc = self.sample_counter.astype(np.int64)
        step = (sc[1:] - sc[:-1]) % COUNTER_MOD
        return np.flatnonzero(step != 1) + 1

    def describe(self):
        """One line: file, samples, seconds, channels, rate, classes, segments."""
        return "%s: %d samples (%.1f s) x %d ch at %g Hz, %d segments, %d classes, ADC %d..%d" % (
            self.name, self.n_samples, self.n_samples / self.fs, self.n_channels, self.fs,
            len(self.segment_starts), len(self.class_names), self.adc_min, self.adc_max)

    def to_arrays(self):
        """Dict of the format-1 keys (what `save_recording` writes)."""
        d = {
            "format": np.array(FORMAT),
            "format_version": np.array(FORMAT_VERSION, dtype=np.int64),
            "emg": self.emg,
            "fs": np.array(self.fs, dtype=np.float64),
            "channel_names": np.array(self.channel_names, dtype=str),
            "adc_bits": np.array(self.adc_bits, dtype=np.int64),
            "adc_min": np.array(self.adc_min, dtype=np.int64),
            "adc_max": np.array(self.adc_max, dtype=np.int64),
            "gain": np.array(self.gain, dtype=np.float64),
            "labels": self.labels,
            "class_names": np.array(self.class_names, dtype=str),
            "segment_starts": self.segment_starts,
            "segment_lengths": self.segment_lengths,
            "segment_repetition": self.segment_repetition,
            "subject": np.array(self.subject),
            "session": np.array(self.session),
            "sample_counter": self.sample_counter,
        }
        for k in OPTIONAL_KEYS:
            if k in self.extra:
                d[k] = np.array(str(self.extra[k]))
        return d


# --- reading ---
def _read_npz(path):
    try:
        with np.load(path, allow_pickle=False) as z:
            if not isinstance(z, np.lib.npyio.NpzFile):
                raise RecordingError(path, "not an .npz archive (a single .npy array?)")
            return {k: z[k] for k in z.files}
    except RecordingError:
        raise
    except FileNotFoundError:
        raise RecordingError(path, "no such file") from None
    except IsADirectoryError:
        raise RecordingError(path, "is a folder, not a recording file") from None
    except ValueError as e:
        if "pickle" in str(e):          # np.load's advice to allow pickles is wrong here
            raise RecordingError(path, "not an .npz recording (a text or pickle file?); CSV/TSV "
                                 "tables: `trainer convert FILE --fs HZ --out FILE.npz`") from None
        raise RecordingError(path, "unreadable .npz (truncated or corrupt?): %s" % e) from None
    except (zipfile.BadZipFile, EOFError, zlib.error, OSError, KeyError) as e:
        raise RecordingError(path, "unreadable .npz (truncated or corrupt?): %s: %s"
                             % (type(e).__name__, e)) from None


def _str(path, data, key, default=None):
    if key not in data:
        if default is None:
            raise RecordingError(path, "missing key %r" % key)
        return default
    v = data[key]
    if v.shape != () or v.dtype.kind != "U":
        raise RecordingError(path, "%r must be a string scalar, got %s %s" % (key, v.dtype, v.shape))
    return str(v[()])


def _strs(path, data, key, n=None):
    v = data[key]
    if v.ndim != 1 or (v.size and v.dtype.kind != "U"):
        raise RecordingError(path, "%r must be a 1-D string array, got %s %s" % (key, v.dtype, v.shape))
    if n is not None and len(v) != n:
        raise RecordingError(path, "%r has %d entries, expected %d" % (key, len(v), n))
    return [str(x) for x in v]


def _num(path, data, key, kind):
    v = data[key]
    if v.shape != () or v.dtype.kind not in kind:
        raise RecordingError(path, "%r must be a numeric scalar of kind %r, got %s %s"
                             % (key, kind, v.dtype, v.shape))
    return v[()].item()


def _vec(path, data, key, n=None, kinds="iu"):
    v = data[key]
    if v.ndim != 1 or (v.size and v.dtype.kind not in kinds):
        raise RecordingError(path, "%r must be a 1-D integer array, got %s %s" % (key, v.dtype, v.shape))
    if n is not None and len(v) != n:
        raise RecordingError(path, "%r has %d entries, expected %d" % (key, len(v), n))
    return v


def _check_emg(path, data):
    emg = data["emg"]
    if emg.ndim != 2 or emg.shape[1] < 1:
        raise RecordingError(path, "'emg' must be 2-D [samples, channels], got shape %s" % (emg.shape,))
    if emg.dtype not in (np.int16, np.uint16):
        raise RecordingError(path, "'emg' must be int16 or uint16 raw counts, got %s" % emg.dtype)
    return emg


def _load_myohand(path, data):
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        raise RecordingError(path, "missing key(s) %s" % ", ".join(map(repr, missing)))
    unexpected = sorted(set(data) - set(REQUIRED_KEYS) - set(OPTIONAL_KEYS))
    if unexpected:
        raise RecordingError(path, "unexpected key(s) %s for %s version %d"
                             % (", ".join(map(repr, unexpected)), FORMAT, FORMAT_VERSION))
    version = _num(path, data, "format_version", "iu")
    if version != FORMAT_VERSION:
        raise RecordingError(path, "format_version %r not supported (this trainer reads %d)"
                             % (version, FORMAT_VERSION))
    emg = _check_emg(path, data)
    n, nch = emg.shape
    labels = data["labels"]
    if labels.dtype != np.int8 or labels.shape != (n,):
        raise RecordingError(path, "'labels' must be int8 of shape (%d,), got %s %s"
                             % (n, labels.dtype, labels.shape))
    sc = data["sample_counter"]
    if sc.dtype != np.uint32 or sc.shape != (n,):
        raise RecordingError(path, "'sample_counter' must be uint32 of shape (%d,), got %s %s"
                             % (n, sc.dtype, sc.shape))
    ns = len(_vec(path, data, "segment_starts"))
    adc_min = _num(path, data, "adc_min", "iu")
    if (adc_min < 0) != (emg.dtype == np.int16):
        raise RecordingError(path, "'emg' is %s but adc_min is %d (int16 iff adc_min < 0)"
                             % (emg.dtype, adc_min))
    extra = {k: _str(path, data, k) for k in OPTIONAL_KEYS if k in data}
    return Recording(
        emg, _num(path, data, "fs", "iuf"), labels,
        segment_starts=data["segment_starts"],
        segment_lengths=_vec(path, data, "segment_lengths", ns),
        segment_repetition=_vec(path, data, "segment_repetition", ns),
        channel_names=_strs(path, data, "channel_names", nch),
        class_names=_strs(path, data, "class_names"),
        adc_bits=_num(path, data, "adc_bits", "iu"), adc_min=adc_min,
        adc_max=_num(path, data, "adc_max", "iu"), gain=_num(path, data, "gain", "iuf"),
        subject=_str(path, data, "subject"), session=_str(path, data, "session"),
        sample_counter=sc, path=path, extra=extra)


def _load_shared(path, data):
    missing = [k for k in SHARED_REQUIRED if k not in data]
    if missing:
        raise RecordingError(path, "missing key(s) %s (neither a %s file nor the shared layout)"
                             % (", ".join(map(repr, missing)), FORMAT))
    emg = _check_emg(path, data)
    n, nch = emg.shape
    labels = _vec(path, data, "labels", n)
    starts = _vec(path, data, "segment_starts")
    ns = len(starts)
    lengths = _vec(path, data, "segment_lengths", ns)
    reps = None
    if "segment_repetition" in data:
        reps = _vec(path, data, "segment_repetition", ns)
    if "repetition" in data:
        rep = _vec(path, data, "repetition", n)
        ok = (starts >= 0) & (starts < n)
        from_samples = rep[starts[ok]]
        if reps is None:
            if not ok.all():
                raise RecordingError(path, "segment_starts outside 0..%d" % (n - 1))
            reps = from_samples
        elif not np.array_equal(from_samples, reps[ok]):
            i = int(np.flatnonzero(from_samples != reps[ok])[0])
            raise RecordingError(path, "segment %d: segment_repetition %d but repetition[%d] = %d"
                                 % (i, reps[ok][i], starts[ok][i], from_samples[i]))
    kw = {}
    if "channel_names" in data:
        kw["channel_names"] = _strs(path, data, "channel_names", nch)
    if "class_names" in data:
        kw["class_names"] = _strs(path, data, "class_names")
    if emg.dtype == np.int16:
        adc = (-32768, 32767)
    else:
        adc = (0, 65535)
    extra = {k: data[k] for k in data if k not in SHARED_REQUIRED + SHARED_USED}
    return Recording(
        emg, _num(path, data, "fs", "iuf"), labels, segment_starts=starts,
        segment_lengths=lengths, segment_repetition=reps, adc_bits=16, adc_min=adc[0],
        adc_max=adc[1], subject=_str(path, data, "subject", ""),
        session=_str(path, data, "session", ""), path=path, extra=extra, **kw)


def load_recording(path):
    """Read one recording (.npz, own format or the shared layout) -> Recording."""
    path = os.fspath(path)
    if path.lower().endswith((".csv", ".tsv", ".txt")) and os.path.isfile(path):
        raise RecordingError(path, "a text table, not a recording: convert it first with "
                             "`trainer convert %s --fs HZ --out FILE.npz` (see host.tabular)" % path)
    data = _read_npz(path)
    if "format" in data:
        fmt = _str(path, data, "format")
        if fmt != FORMAT:
            raise RecordingError(path, "format %r is not %r" % (fmt, FORMAT))
        return _load_myohand(path, data)
    return _load_shared(path, data)


def expand_paths(paths):
    """Files as given, folders replaced by their *.npz files (sorted by name)."""
    out = []
    for p in paths:
        p = os.fspath(p)
        if os.path.isdir(p):
            found = sorted(os.path.join(p, f) for f in os.listdir(p)
                           if f.endswith(".npz") and os.path.isfile(os.path.join(p, f)))
            if not found:
                tables = [f for f in os.listdir(p) if f.lower().endswith((".csv", ".tsv"))]
                raise RecordingError(p, "folder holds no .npz recordings%s" % (
                    "; its %d CSV/TSV files: `trainer convert %s --fs HZ --out FILE.npz` first"
                    % (len(tables), p) if tables else ""))
            out.extend(found)
        elif os.path.exists(p):
            out.append(p)
        else:
            raise RecordingError(p, "no such file or folder")
    return out


def load_recordings(paths):
    """Load every recording named by `paths` (files or folders) -> list of Recording."""
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    return [load_recording(p) for p in expand_paths(paths)]


# --- writing ---
def save_recording(path, rec):
    """Write `rec` in format 1 to `path` atomically (temp file in the same folder,
    fsync, os.replace): a reader sees the old file or the whole new one; the
    file gets the user's umask mode (`host.files`)."""
    path = os.fspath(path)
    rec.validate()
    arrays = rec.to_arrays()
    with atomic_open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    return path
