"""Choose the decision-smoothing defaults (VOTE_N, ONSET_K, CONF_MIN_Q14) by measurement.

Source: real EMG, the shared 3DC replays (../shared/datasets/3dc). For each
participant a network is trained on `pNN_train` (trainer fit, 3 channels
chosen by the trainer) and the device pipeline (device.dsp.pipeline.Classifier,
integer kernels) classifies every window of the continuous `pNN_test`
stream (segments in recording order, so gestures change at segment
boundaries the way a user changes them). The raw (class, confidence) stream
then goes through device.hand.control.Smoother for each setting.

Per setting, pooled over participants:
  acc      smoothed decision accuracy, windows >= SETTLE ms after a change
  false/min  movement onsets that do not match the true gesture, per minute
  wrong%   windows with a movement decided that is not the true one (any time)
  onset    median delay from a change into a movement to the first window deciding it (ms)
  miss%    changes into a movement never decided before the next change
  release  median delay from the end of a movement to the decision leaving it (ms)
The delays include the classifier's own (raw classifier = N1 K1 thr0 row).

With `--source sim` the same is done on hal_sim: `python -m hal_sim.recordings`
writes training and test sessions of the default simulated subject (2 kHz,
hop 32 ms), the network is trained on the training sessions and the test
session is the stream.

    python benchmarks/control_tuning.py [--source 3dc|sim] [--participants 2-7] [--data DIR] [--json]

Note: this scores the 3DC *test* streams, so it must not choose settings; it
chose hand_config's fallback defaults before that rule. Per-user settings are
now chosen on the training recording only (`trainer/calibrate.py`) and scored
by `benchmarks/online_replay.py`.
"""

import argparse
import json
import subprocess
import sys
import tempfile
from array import array
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from device import hand_config as hc  # noqa: E402
from host.checks import UsageError, int_span  # noqa: E402
from host.pyfile import import_file  # noqa: E402
from device.hand.control import Smoother, actions_for  # noqa: E402
from device.model import load_model  # noqa: E402
from device.dsp.pipeline import Classifier  # noqa: E402

SETTLE_MS = 300
SETTINGS = [(1, 1, 0), (1, 1, 9830), (3, 2, 0), (3, 2, 8192), (5, 2, 6554), (5, 3, 0), (5, 3, 6554), (5, 3, 8192),
            (5, 3, 9830), (5, 2, 8192), (5, 4, 0), (5, 4, 8192), (7, 3, 8192), (7, 4, 0), (7, 4, 8192),
            (9, 5, 8192)]



def train(data, pid, tmp, train_path=None):
    out = Path(tmp) / ("w_p%02d.py" % pid)
    cmd = [sys.executable, "-m", "trainer.cli", "fit", str(train_path or data / ("p%02d_train.npz" % pid)),
           "--channels", "auto:3", "--out", str(out), "--force", "--quiet"]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    if r.returncode != 0:
        raise RuntimeError("trainer fit failed for p%02d:\n%s" % (pid, r.stderr[-2000:]))
    return out


def raw_stream(model, emg, labels):
    """(true label, raw class, confidence Q14) per window of the continuous stream."""
    clf = Classifier(model)
    ring = clf.ring
    x = emg[:, list(model.electrodes)].astype(np.int64)
    x = np.clip(x, model.adc_min, model.adc_max)
    frame = array("i", [0] * model.channels)
    out = []
    for t in range(len(x)):
        row = x[t]
        for c in range(model.channels):
            frame[c] = int(row[c])
        ring.push_frame(frame)
        k = clf.step()
        if k >= 0:
            out.append((int(labels[t]), k, clf.confidence))
    return out


def evaluate(streams, hop_ms, n, k, thr):
    settle = max(1, round(SETTLE_MS / hop_ms))
    ok = tot = wrong = 0
    false_on = 0
    rest_windows = 0
    onsets, releases = [], []
    missed = changes = 0
    for names, s in streams:
        acts, rest = actions_for(names, hc)
        sm = Smoother(len(names), rest, n, k, thr)
        dec = [sm.step(c, q) for _, c, q in s]
        truth = [y for y, _, _ in s]
        since = 10 ** 9
        prev_d = rest
        for i, (y, d) in enumerate(zip(truth, dec)):
            if i and y != truth[i - 1]:
                since = 0
            else:
                since += 1
            if since >= settle:
                tot += 1
                ok += d == y
            if d != rest and d != y:
                wrong += 1
            if d != rest and d != prev_d and d != y:
                false_on += 1
            if y == rest:
                rest_windows += 1
            prev_d = d
        # delays at each change of the true gesture
        bounds = [i for i in range(1, len(truth)) if truth[i] != truth[i - 1]] + [len(truth)]
        for a, b in zip(bounds, bounds[1:]):
            y = truth[a]
            old = truth[a - 1]
            if y != rest:
                changes += 1
                hit = next((i for i in range(a, b) if dec[i] == y), None)
                if hit is None:
                    missed += 1
                else:
                    onsets.append((hit - a + 1) * hop_ms)
            if old != rest:
                # first window at or after the change whose decision is no longer the old movement
                rel = next((i for i in range(a, b) if dec[i] != old), None)
                if rel is not None:
                    releases.append((rel - a + 1) * hop_ms)
    minutes = sum(len(s) for _, s in streams) * hop_ms / 60000.0
    return {
        "acc": 100.0 * ok / max(1, tot),
        "false_per_min": false_on / minutes,
        "wrong_pct": 100.0 * wrong / max(1, sum(len(s) for _, s in streams)),
        "onset_ms": float(np.median(onsets)) if onsets else float("nan"),
        "miss_pct": 100.0 * missed / max(1, changes),
        "release_ms": float(np.median(releases)) if releases else float("nan"),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--source", choices=("3dc", "sim"), default="3dc")
    ap.add_argument("--participants", default="2-7")
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "datasets" / "3dc"))
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    try:
        pids = int_span(a.participants, 1, 99, "--participants")
    except UsageError as e:
        print("control_tuning.py: error: %s" % e, file=sys.stderr)
        return 2
    if a.source == "sim":
        return main_sim(a)
    data = Path(a.data)
    if not (data / "README.md").exists():
        print("no 3DC data at %s" % data, file=sys.stderr)
        return 2
    streams = []
    hop_ms = None
    with tempfile.TemporaryDirectory() as tmp:
        for pid in pids:
            w = train(data, pid, tmp)
            model = load_model(import_file(w))
            d = np.load(data / ("p%02d_test.npz" % pid))
            s = raw_stream(model, d["emg"], d["labels"])
            streams.append((model.class_names, s))
            hop_ms = 1000.0 * model.hop / model.fs
            print("p%02d: %d windows, channels %s, raw accuracy %.1f %%"
                  % (pid, len(s), list(model.electrodes), 100.0 * sum(y == c for y, c, _ in s) / len(s)),
                  file=sys.stderr)
    print("3DC test streams, %d participants, hop %.0f ms (window %d samples at %d Hz)"
          % (len(streams), hop_ms, model.window, model.fs))
    return table(streams, hop_ms, a, pids)


def main_sim(a):
    streams = []
    with tempfile.TemporaryDirectory() as tmp:
        r = subprocess.run([sys.executable, "-m", "hal_sim.recordings", "--out", tmp], capture_output=True,
                           text=True, cwd=ROOT)
        if r.returncode != 0:
            raise RuntimeError("hal_sim.recordings failed:\n%s" % r.stderr[-2000:])
        w = train(None, 0, tmp, train_path=Path(tmp) / "train")
        model = load_model(import_file(w))
        for f in sorted((Path(tmp) / "test").glob("*.npz")):
            d = np.load(f)
            s = raw_stream(model, d["emg"], d["labels"])
            streams.append((model.class_names, s))
            print("%s: %d windows, raw accuracy %.1f %%" % (f.name, len(s),
                  100.0 * sum(y == c for y, c, _ in s) / len(s)), file=sys.stderr)
    hop_ms = 1000.0 * model.hop / model.fs
    print("hal_sim test sessions (%d), hop %.0f ms (window %d samples at %d Hz)"
          % (len(streams), hop_ms, model.window, model.fs))
    return table(streams, hop_ms, a, "sim")


def table(streams, hop_ms, a, who):
    print("%-4s %-4s %-6s %7s %9s %7s %9s %6s %10s  %s" % ("N", "K", "thr", "acc%", "false/min", "wrong%",
                                                          "onset_ms", "miss%", "release_ms", "added delay"))
    rows = []
    for n, k, thr in SETTINGS:
        r = evaluate(streams, hop_ms, n, k, thr)
        r.update(N=n, K=k, thr_q14=thr)
        rows.append(r)
        print("%-4d %-4d %-6.2f %7.1f %9.1f %7.1f %9.0f %6.1f %10.0f  onset +%d, release +%d windows"
              % (n, k, thr / 16384.0, r["acc"], r["false_per_min"], r["wrong_pct"], r["onset_ms"],
                 r["miss_pct"], r["release_ms"], k - 1, (n + 1) // 2 - 1))
    if a.json:
        print(json.dumps({"hop_ms": hop_ms, "source": a.source, "participants": who, "rows": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
