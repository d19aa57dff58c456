"""Other people's recordings: CSV/TSV files and folders of one file per
gesture -> a `host.recording.Recording`.

A table has one column per EMG channel, optionally a label column (gesture
name or index per sample) and a time column (seconds). Comment lines start
with `#`; a comment `# fs = 2000` (or `fs: 2000 Hz`) gives the rate. The
delimiter comes from the extension (.tsv: tab) or the first data line
(comma, semicolon, tab, spaces). A first row with any non-numeric cell is the
header (column names); without one, columns are named by index (0, 1, ...).

Classes: `class_names` if given (needed when labels are numbers), else the
names found: those among the device's names (`device.config.CLASS_NAMES`)
in its order, then the others in the order they first appear (a recording
written as a table and converted back keeps its classes' order when it
follows that rule, as the 3DC files do).

Labels, in order of precedence: `label` (one gesture for the whole file), the
label column (`label_column`, or the header's `label`/`class`/`gesture`/
`labels` column), or, for files in a folder, the file's name: LibEMG-style
`C_<k>` (class index) and `R_<r>` (repetition) tokens, e.g. `R_0_C_2.csv`, or
a gesture name with an optional repetition number, `grasp_1.csv`, or the
name of the sub-folder the file is in (`grasp/3.csv`).

Counts: the format stores raw integer ADC counts. Integer data is kept as is
(ADC range from `adc_range`, else int16 if any value is negative, else the
board's 12-bit 0..4095 if it fits, else 0..65535: the report says which);
non-integer data needs `scale` (counts per unit, stored as round(v * scale)).

Several files become one recording: each file (or label run) a segment,
and the sample counter jumps between files so no window straddles two.
Every ambiguity raises `TabularError` naming the file and the problem.
"""

import csv
import os
import re

import numpy as np

from device import config
from host.recording import Recording, RecordingError

TABLE_EXTS = (".csv", ".tsv", ".txt")
LABEL_COLUMNS = ("label", "labels", "class", "gesture", "target")
TIME_COLUMNS = ("time", "t", "timestamp", "time_s", "seconds")
_FS_COMMENT = re.compile(r"#\s*(?:fs|sampling[_ ]rate|sample[_ ]rate)\s*[=:]\s*([0-9.eE+-]+)", re.I)
_LIBEMG = re.compile(r"(?:^|[_\-.])([CR])_?(\d+)(?=$|[_\-.])", re.I)
_NAME_REP = re.compile(r"^(.*?)[_\-]?(\d+)$")


class TabularError(RecordingError):
    """A table that cannot be converted without guessing (message says why)."""


def is_table(path):
    return os.fspath(path).lower().endswith(TABLE_EXTS)


def _number(s):
    try:
        float(s)
        return True
    except ValueError:
        return False


def read_table(path, delimiter=None):
    """(header or None, rows [list of str lists], fs from a comment or None)."""
    path = os.fspath(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            lines = fh.read().splitlines()
    except FileNotFoundError:
        raise TabularError(path, "no such file") from None
    except UnicodeDecodeError:
        raise TabularError(path, "not a text file (CSV/TSV expected)") from None
    except OSError as e:
        raise TabularError(path, "cannot read: %s" % e) from None
    fs = None
    data = []
    for ln in lines:
        s = ln.strip()
        if not s:
            continue
        if s.startswith("#"):
            m = _FS_COMMENT.match(s)
            if m:
                fs = float(m.group(1))
            continue
        data.append(ln)
    if not data:
        raise TabularError(path, "no data rows")
    if delimiter is None:
        if path.lower().endswith(".tsv"):
            delimiter = "\t"
        else:
            first = data[0]
            delimiter = next((d for d in (",", ";", "\t") if d in first), None)
    if delimiter is None:
        rows = [ln.split() for ln in data]
    else:
        rows = [[c.strip() for c in r] for r in csv.reader(data, delimiter=delimiter)]
    header = None
    if any(not _number(c) for c in rows[0]):
        header, rows = rows[0], rows[1:]
        if len(set(header)) != len(header):
            raise TabularError(path, "header names a column twice: %s" % ", ".join(header))
    width = len(header) if header else len(rows[0]) if rows else 0
    for i, r in enumerate(rows):
        if len(r) != width:
            raise TabularError(path, "data row %d has %d columns, expected %d (delimiter %r)"
                               % (i + 1, len(r), width, delimiter or "whitespace"))
    if not rows:
        raise TabularError(path, "a header but no data rows")
    return header, rows, fs


def _line_of(path, row, has_header):
    """Line number (1-based) in file `path` of data row `row` (0-based; comment
    and blank lines skipped, as `read_table` does)."""
    k = -1 - (1 if has_header else 0)
    with open(path, newline="", encoding="utf-8-sig") as fh:
        for n, line in enumerate(fh, 1):
            if line.strip() and not line.lstrip().startswith("#"):
                k += 1
                if k == row:
                    return n
    return row + 1


def _col(header, width, spec, path, what):
    """Column index of `spec` (a header name or an index)."""
    names = header or [str(i) for i in range(width)]
    if spec in names:
        return names.index(spec)
    try:
        i = int(spec)
    except (TypeError, ValueError):
        raise TabularError(path, "%s %r is not a column (columns: %s)" % (what, spec, ", ".join(names))) from None
    if not 0 <= i < width:
        raise TabularError(path, "%s %d outside the %d columns" % (what, i, width))
    return i


def _label_from_name(path):
    """(gesture name or None, class index or None, repetition or None) from a file name."""
    stem = os.path.splitext(os.path.basename(path))[0]
    tokens = {k.upper(): int(v) for k, v in _LIBEMG.findall(stem)}
    if "C" in tokens:
        return None, tokens["C"], tokens.get("R")
    m = _NAME_REP.match(stem)
    if m and m.group(1):
        return m.group(1), None, int(m.group(2))
    if m:                                   # a bare number: the folder names the gesture
        return os.path.basename(os.path.dirname(path)), None, int(m.group(2))
    return stem, None, None


class Table:
    """One file's EMG columns (float [n, C]) and labels (list of str or int per sample, or None)."""

    def __init__(self, path, emg, names, labels, fs, rep=None):
        self.path, self.emg, self.names, self.labels, self.fs, self.rep = path, emg, names, labels, fs, rep


def load_table(path, fs=None, label_column=None, label=None, channels=None, delimiter=None,
               from_name=False):
    path = os.fspath(path)
    header, rows, fs_file = read_table(path, delimiter)
    width = len(rows[0])
    names = header or [str(i) for i in range(width)]
    lower = [h.lower() for h in names]
    lab_i = None
    if label_column is not None:
        lab_i = _col(header, width, label_column, path, "--label-column")
    elif header and label is None:
        found = [i for i, h in enumerate(lower) if h in LABEL_COLUMNS]
        if len(found) > 1:
            raise TabularError(path, "several label columns (%s): give --label-column"
                               % ", ".join(names[i] for i in found))
        lab_i = found[0] if found else None
    time_i = [i for i, h in enumerate(lower) if header and h in TIME_COLUMNS and i != lab_i]
    if channels is not None:
        ch_i = [_col(header, width, c, path, "--channels column") for c in channels]
        if lab_i in ch_i:
            raise TabularError(path, "column %s is both a channel and the label" % names[lab_i])
    else:
        ch_i = [i for i in range(width) if i != lab_i and i not in time_i]
    if not ch_i:
        raise TabularError(path, "no EMG columns left (columns: %s)" % ", ".join(names))
    cells = np.asarray(rows, dtype=object)
    try:
        emg = cells[:, ch_i].astype(np.float64)
    except ValueError:
        bad = next(j for j in ch_i if not all(_number(v) for v in cells[:, j]))
        ok = [_number(v) for v in cells[:, bad]]
        if not any(ok):             # a whole column of text: the labels, or not EMG
            raise TabularError(path, "column %r is not numeric (no cell holds a number); if it holds the gestures give "
                                     "--label-column %s, or pick the EMG columns with --channels"
                               % (names[bad], names[bad])) from None
        r = ok.index(False)
        v = cells[r, bad]
        raise TabularError(path, "data row %d (line %d), column %r: %s is not a number; fix or delete "
                                 "that row" % (r + 1, _line_of(path, r, header is not None), names[bad],
                                               "an empty cell" if v == "" else repr(v))) from None
    if not np.isfinite(emg).all():
        r = int(np.flatnonzero(~np.isfinite(emg).all(axis=1))[0])
        raise TabularError(path, "data row %d holds a value that is not finite (nan/inf)" % (r + 1))
    if time_i:
        try:
            t = cells[:, time_i[0]].astype(np.float64)
        except ValueError:
            raise TabularError(path, "time column %r is not numeric" % names[time_i[0]]) from None
        dt = np.diff(t)
        if len(dt) and (dt <= 0).any():
            raise TabularError(path, "time column %r does not increase" % names[time_i[0]])
        if len(dt):
            med = float(np.median(dt))
            if np.abs(dt - med).max() > 0.01 * med:
                raise TabularError(path, "time column %r is not evenly spaced (%.6g..%.6g s): "
                                         "resample first" % (names[time_i[0]], dt.min(), dt.max()))
            fs_t = 1.0 / med
            if fs_file is not None and abs(fs_t - fs_file) > 0.01 * fs_file:
                raise TabularError(path, "the comment says fs %g Hz, the time column %g Hz" % (fs_file, fs_t))
            fs_file = fs_file or round(fs_t, 6)
    if fs is not None and fs_file is not None and abs(fs - fs_file) > 1e-6 * fs:
        raise TabularError(path, "--fs %g but the file says %g Hz" % (fs, fs_file))
    fs = fs if fs is not None else fs_file
    if fs is None:
        raise TabularError(path, "the file does not give its sample rate: give --fs HZ")
    rep = None
    if label is not None:
        labels = [label] * len(rows)
    elif lab_i is not None:
        raw = [str(v) for v in cells[:, lab_i]]
        if "" in raw:
            r = raw.index("")
            raise TabularError(path, "data row %d (line %d): the label column %r is empty; every sample "
                                     "needs its gesture" % (r + 1, _line_of(path, r, header is not None),
                                                            names[lab_i]))
        labels = [int(float(v)) if _number(v) else v for v in raw]
        if any(isinstance(v, int) for v in labels) and any(isinstance(v, str) for v in labels):
            raise TabularError(path, "label column %r mixes numbers and names" % names[lab_i])
    elif from_name:
        gname, gidx, rep = _label_from_name(path)
        labels = [gidx if gidx is not None else gname] * len(rows)
    else:
        raise TabularError(path, "no label column (%s) and no --label: say which gesture the "
                                 "samples are" % "/".join(LABEL_COLUMNS))
    return Table(path, emg, [names[i] for i in ch_i], labels, float(fs), rep)


def expand(paths):
    """(file, in_folder) for every table named by `paths` (folders: every table
    below them, sorted)."""
    out = []
    for p in paths:
        p = os.fspath(p)
        if os.path.isdir(p):
            found = []
            for root, dirs, files in os.walk(p):
                dirs.sort()
                found += [os.path.join(root, f) for f in sorted(files) if is_table(f)]
            if not found:
                raise TabularError(p, "folder holds no .csv/.tsv/.txt files")
            out += [(f, True) for f in found]
        elif os.path.isfile(p):
            out.append((p, False))
        else:
            raise TabularError(p, "no such file or folder")
    return out


def convert(paths, fs=None, label_column=None, label=None, class_names=None, channels=None,
            adc_range=None, scale=None, delimiter=None, subject="", session=""):
    """Tables -> (Recording, notes [str]). See the module docstring."""
    files = expand(paths)
    tables = [load_table(f, fs, label_column, label, channels, delimiter, from_name=infolder)
              for f, infolder in files]
    ref = tables[0]
    for t in tables[1:]:
        if t.names != ref.names:
            raise TabularError(t.path, "columns %s differ from %s in %s" % (t.names, ref.names, ref.path))
        if t.fs != ref.fs:
            raise TabularError(t.path, "fs %g Hz differs from %g Hz in %s" % (t.fs, ref.fs, ref.path))
    notes = []
    # classes
    values = [v for t in tables for v in dict.fromkeys(t.labels)]
    ints = [v for v in values if isinstance(v, int)]
    strs = [v for v in values if isinstance(v, str)]
    if ints and strs:
        raise TabularError(paths[0], "some files label gestures by index, others by name")
    if class_names is None:
        if ints:
            raise TabularError(tables[0].path, "gestures are given by index (%s): give --classes with "
                               "their names in index order, e.g. %s"
                               % (",".join(map(str, sorted(set(ints)))), ",".join(config.CLASS_NAMES)))
        uniq = list(dict.fromkeys(strs))
        # the device's order for the names it knows, then the others as they first appear
        class_names = [c for c in config.CLASS_NAMES if c in uniq] + \
            [c for c in uniq if c not in config.CLASS_NAMES]
        if not set(uniq) <= set(config.CLASS_NAMES):
            notes.append("classes: %s (the device's names in its order, then the others as they first "
                         "appear; give --classes to set the order, the same for every file of a subject)"
                         % ",".join(class_names))
    class_names = list(class_names)
    if len(set(class_names)) != len(class_names):
        raise TabularError(paths[0], "--classes names a class twice: %s" % ",".join(class_names))
    for t in tables:
        for v in dict.fromkeys(t.labels):
            if isinstance(v, int) and not 0 <= v < len(class_names):
                raise TabularError(t.path, "label %d outside the %d classes %s" % (v, len(class_names), class_names))
            if isinstance(v, str) and v not in class_names:
                raise TabularError(t.path, "gesture %r is not one of the classes %s" % (v, ",".join(class_names)))
    # counts
    emg = np.concatenate([t.emg for t in tables])
    if scale is not None:
        emg = np.round(emg * scale)
    elif not np.array_equal(emg, np.round(emg)):
        r, c = (int(v[0]) for v in np.nonzero(emg != np.round(emg)))
        raise TabularError(tables[0].path, "values are not integer ADC counts (e.g. %r): give --scale "
                           "COUNTS_PER_UNIT (stored as round(value * scale)) and --adc-range"
                           % float(emg[r, c]))
    lo, hi = int(emg.min()), int(emg.max())
    if adc_range is None:
        if lo < 0:
            adc_range = (-32768, 32767)
        elif hi <= config.ADC_MAX:
            adc_range = (config.ADC_MIN, config.ADC_MAX)
        else:
            adc_range = (0, 65535)
        notes.append("ADC range %d..%d assumed from the values %d..%d (give --adc-range to set it)"
                     % (adc_range + (lo, hi)))
    if lo < adc_range[0] or hi > adc_range[1]:
        raise TabularError(tables[0].path, "values %d..%d outside the ADC range %d..%d"
                           % (lo, hi, adc_range[0], adc_range[1]))
    # labels, segments, repetitions, counters (a jump between files)
    labels, starts, lengths, reps, counter = [], [], [], [], []
    seen = {}
    pos = c0 = 0
    for t in tables:
        idx = np.asarray([v if isinstance(v, int) else class_names.index(v) for v in t.labels], dtype=np.int64)
        change = np.flatnonzero(np.diff(idx)) + 1
        for a, b in zip(np.r_[0, change], np.r_[change, len(idx)]):
            k = int(idx[a])
            rep = t.rep if t.rep is not None and len(change) == 0 else seen.get(k, 0)
            seen[k] = max(seen.get(k, 0), rep + 1)
            starts.append(pos + int(a))
            lengths.append(int(b - a))
            reps.append(rep)
        labels.append(idx)
        counter.append(np.arange(c0, c0 + len(idx)))
        pos += len(idx)
        c0 += len(idx) + 1                  # a gap: no window spans two files
    order = np.argsort(starts, kind="stable")
    try:
        rec = Recording(emg.astype(np.int64), ref.fs, np.concatenate(labels).astype(np.int8),
                        segment_starts=np.asarray(starts)[order], segment_lengths=np.asarray(lengths)[order],
                        segment_repetition=np.asarray(reps)[order], channel_names=ref.names,
                        class_names=class_names, adc_min=adc_range[0], adc_max=adc_range[1],
                        subject=subject, session=session,
                        sample_counter=np.concatenate(counter) % (1 << 32),
                        extra={"source": "converted from %d table file(s): %s%s"
                               % (len(tables), ", ".join(os.path.basename(t.path) for t in tables[:5]),
                                  ", ..." if len(tables) > 5 else "")})
    except RecordingError as e:
        raise TabularError(tables[0].path, e.problem) from None
    return rec, notes
