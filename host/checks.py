"""Command-line argument checks shared by `trainer` and `python -m hal_sim`,
run before any long work starts. Each raises `UsageError` with one line
naming the option and the problem; the tools print it and exit 2.
"""

import argparse
import os

from device import config

EXIT_USAGE = 2              # a user's command-line mistake
EXIT_INTERRUPTED = 130      # Ctrl-C (128 + SIGINT)

# formats matplotlib writes (checked without importing it)
PLOT_FORMATS = ("png", "pdf", "svg", "jpg", "jpeg", "eps", "ps", "tif", "tiff", "webp")
RECORDING_EXTS = (".npz",)
TABULAR_EXTS = (".csv", ".tsv", ".txt")


class UsageError(ValueError):
    """A command-line mistake; str(e) is the one line to print."""


def fail(msg):
    raise UsageError(msg)


class Parser(argparse.ArgumentParser):
    """argparse whose usage mistake raises UsageError(message) instead of
    printing the usage: the tool prints the one line and exits 2."""

    def error(self, message):
        raise UsageError(message)


def positive(value, option, integer=False):
    """value > 0 (finite)."""
    if value is None:
        return value
    if not (value > 0 and value == value and value != float("inf")):
        fail("%s must be > 0, got %r" % (option, value))
    return value


def at_least(value, low, option):
    if value is not None and not value >= low:
        fail("%s must be >= %s, got %r" % (option, low, value))
    return value


def int_range(value, low, high, option):
    if value is not None and not low <= value <= high:
        fail("%s must be %d..%d, got %r" % (option, low, high, value))
    return value


def out_file(path, option="--out", force=True, exts=None):
    """`path` can be written: its folder exists and is writable, it is not a
    folder, and (unless `force`) no file is there yet."""
    if not path:
        fail("%s needs a file name, got %r" % (option, path))
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        fail("%s %s is a folder; give a file name" % (option, path))
    if not os.path.isdir(folder):
        fail("%s %s: folder %s does not exist" % (option, path, folder))
    if not os.access(folder, os.W_OK):
        fail("%s %s: folder %s is not writable" % (option, path, folder))
    if exts is not None and not path.lower().endswith(tuple(exts)):
        fail("%s %s: the file name must end in %s" % (option, path, " or ".join(exts)))
    if not force and os.path.exists(path):
        fail("%s %s exists; give another name or --force to overwrite it" % (option, path))
    return path


def plot_file(path, option="--plot"):
    """A figure file matplotlib can write (format from the extension)."""
    if path is None:
        return None
    ext = os.path.splitext(path)[1].lower().lstrip(".")
    if ext not in PLOT_FORMATS:
        fail("%s %s: unknown image format %r (use .%s)" % (option, path, ext, ", .".join(PLOT_FORMATS[:3])))
    return out_file(path, option)


def in_file(path, option, what="file"):
    """An existing, readable file."""
    if not path:
        fail("%s needs a %s, got %r" % (option, what, path))
    if os.path.isdir(path):
        fail("%s %s is a folder, not a %s" % (option, path, what))
    if not os.path.exists(path):
        fail("%s %s: no such %s" % (option, path, what))
    if not os.access(path, os.R_OK):
        fail("%s %s: not readable" % (option, path))
    return path


def weights_file(path, option="WEIGHTS"):
    """A weights module: an existing `.py` file (what `trainer fit --out` writes)."""
    in_file(path, option, "weights module")
    if not path.endswith(".py"):
        hint = ""
        if option == "WEIGHTS" and path.lower().endswith(RECORDING_EXTS + TABULAR_EXTS):
            hint = " (it looks like a recording; the weights module comes first)"
        fail("%s %s is not a weights module (.py file written by `trainer fit --out`)%s"
             % (option, path, hint))
    return path


def data_paths(paths, option):
    """Recording files or folders that exist (the readers check the contents)."""
    for p in paths or ():
        if not os.path.exists(p):
            fail("%s %s: no such file or folder" % (option, p))
        if os.path.isfile(p) and p.endswith(".py"):
            fail("%s %s is a Python file, not a recording (weights go elsewhere)" % (option, p))
    return paths


def window_hop(window, hop, feature_set=None, option="--window"):
    """Window/hop in samples as the device accepts them (fd8: power of two)."""
    if window is None:
        return
    if not 2 <= window <= config.MAX_WINDOW:
        fail("%s must be 2..%d samples, got %d" % (option, config.MAX_WINDOW, window))
    if hop is not None and not 1 <= hop <= window:
        fail("--hop must be 1..window (%d) samples, got %d" % (window, hop))
    if feature_set in (None, "fd8") and (window < 8 or window & (window - 1)):
        which = "fd8" if feature_set else "the fd8 pipeline (also run here)"
        fail("%s %d: %s needs a power-of-two window 8..%d (e.g. 128)"
             % (option, window, which, config.MAX_WINDOW))


def index_list(text, n, option, names=None, count=None):
    """Comma-separated channel indices (or names) into 0..n-1 -> list of int;
    no duplicates; exactly `count` entries if given."""
    if text is None:
        return None
    items = [t.strip() for t in str(text).split(",")]
    if not text.strip() or any(not t for t in items):
        fail("%s %r: give comma-separated channel indices, e.g. 0,3,7" % (option, text))
    out = []
    for t in items:
        if names is not None and t in names:
            i = list(names).index(t)
        else:
            try:
                i = int(t)
            except ValueError:
                fail("%s %r: %r is not a channel index%s" % (
                    option, text, t, "" if names is None else " or name (%s)" % ", ".join(names)))
            if not 0 <= i < n:
                fail("%s %r: channel %d outside 0..%d" % (option, text, i, n - 1))
        if i in out:
            fail("%s %r: channel %r given twice" % (option, text, t))
        out.append(i)
    if count is not None and len(out) != count:
        fail("%s %r: %d channels given, %d needed" % (option, text, len(out), count))
    return out


def int_span(text, low, high, option):
    """'A-B' or 'A' (or 'A,B,C') within low..high -> sorted list of ints."""
    out = []
    try:
        for part in str(text).split(","):
            part = part.strip()
            if "-" in part:
                a, b = (int(v) for v in part.split("-", 1))
            else:
                a = b = int(part)
            if a > b:
                fail("%s %r: %d-%d is empty (give low-high)" % (option, text, a, b))
            out.extend(range(a, b + 1))
    except ValueError as e:
        if isinstance(e, UsageError):
            raise
        fail("%s %r: give numbers like 1-12 or 1,3,5" % (option, text))
    bad = [v for v in out if not low <= v <= high]
    if bad:
        fail("%s %r: %d outside %d..%d" % (option, text, bad[0], low, high))
    return sorted(set(out))
