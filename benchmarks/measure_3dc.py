"""Measure the simulated-subject physiology from the shared 3DC recordings and
write it as `hal_sim/calibration.py` (numbers only; hal_sim needs just numpy).

    python benchmarks/measure_3dc.py [--data ../shared/datasets/3dc] [--channels 0,3,7]
                                     [--out hal_sim/calibration.py] [--json]

Per participant (train block = cycles 1-4, test block = cycles 5-8, the
project's 3 channels 0,3,7), with `benchmarks/emg_stats.py`: per-gesture
channel patterns (log RMS over rest), repetition-to-repetition effort and
pattern jitter, the shift between the two blocks, spread within a hold and
at rest, drift within a hold, rest level from one elicitation to the next
and of a block's first rest, rest just before a movement, rest bursts, onset
ramp and overshoot, median frequency, mains share of the rest power.
Deterministic: the same data write the same file.
"""

import argparse
import json
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "benchmarks"))

import numpy as np  # noqa: E402

import emg_stats as st  # noqa: E402

DEFAULT_DATA = os.path.join(ROOT, "..", "shared", "datasets", "3dc")
CHANNELS = (0, 3, 7)
MAINS_HZ_3DC = 60.5            # 60 Hz read at the armband's nominal 1000 Hz (dataset README)
SCALARS = ("effort_log_sd", "jitter_log_sd", "block_shift_log_sd", "hold_log_sd", "rest_log_sd",
           "rest_burst_frac", "rest_rep_level_log_sd", "rest_rep_jitter_log_sd", "rest_first_log_dev", "pre_log_dev",
           "hold_drift_level_log_mean", "hold_drift_level_log_sd", "hold_drift_pattern_log",
           "ramp_ms", "overshoot", "mdf_hz", "mdf_rest_hz", "mains_frac")


def load_participant(data, pid, channels=CHANNELS):
    """(emg float [n, C], fs, [Seg]) of both blocks of participant `pid`."""
    xs, segs, off = [], [], 0
    fs = None
    for block, name in enumerate(("train", "test")):
        d = np.load(os.path.join(data, "p%02d_%s.npz" % (pid, name)))
        fs = float(d["fs"])
        x = d["emg"][:, list(channels)].astype(float)
        y = d["labels"]
        for s, n, r in zip(d["segment_starts"], d["segment_lengths"], d["segment_repetition"]):
            segs.append(st.Seg(int(s) + off, int(n), int(y[s]), int(r), block))
        xs.append(x)
        off += len(x)
    return np.concatenate(xs), fs, segs


def participants(data):
    out = []
    for pid in range(1, 100):
        if all(os.path.isfile(os.path.join(data, "p%02d_%s.npz" % (pid, b))) for b in ("train", "test")):
            out.append(pid)
    return out


def measure(data, channels=CHANNELS):
    rows = {}
    for pid in participants(data):
        x, fs, segs = load_participant(data, pid, channels)
        rows[pid] = st.subject_stats(x, fs, segs, mains_hz=MAINS_HZ_3DC)
        print("p%02d: ratios %s  ramp %.0f ms  mdf %.0f Hz  hold sd %.2f  rest sd %.2f  bursts %.3f"
              % (pid, " ".join("%.1f" % v for v in rows[pid]["rms_ratio"]), rows[pid]["ramp_ms"],
                 rows[pid]["mdf_hz"], rows[pid]["hold_log_sd"], rows[pid]["rest_log_sd"],
                 rows[pid]["rest_burst_frac"]), file=sys.stderr)
    return rows


def summarize(rows):
    pids = sorted(rows)
    pat = np.array([rows[p]["pattern_log"] for p in pids])          # [P, G-1, C]
    summ = {
        "participants": pids,
        "pattern_log_mean": np.round(pat.mean(axis=0), 3).tolist(),
        "pattern_log_sd": np.round(pat.std(axis=0), 3).tolist(),
        "pattern_level_sd": round(float(pat.mean(axis=(1, 2)).std()), 3),
        "pattern_resid_log_sd": np.round((pat - pat.mean(axis=(1, 2), keepdims=True)).std(axis=0), 3).tolist(),
        "rms_ratio_min": np.round(np.min([rows[p]["rms_ratio"] for p in pids], axis=0), 3).tolist(),
        "rms_ratio_max": np.round(np.max([rows[p]["rms_ratio"] for p in pids], axis=0), 3).tolist(),
        "rest_rms_counts_median": round(float(np.median([np.mean(rows[p]["rest_rms"]) for p in pids])), 1),
        "rest_channel_log_sd": round(float(np.median(
            [np.std(np.log(rows[p]["rest_rms"])) for p in pids])), 3),
    }
    for k in SCALARS:
        v = np.array([rows[p][k] for p in pids], dtype=float)
        v = v[np.isfinite(v)]          # pre_log_dev: none for participants who always start moving
        summ[k] = {"median": round(float(np.median(v)), 4), "min": round(float(v.min()), 4),
                   "max": round(float(v.max()), 4), "per_participant": np.round(v, 4).tolist()}
    return summ


def write_module(path, summ, channels, data):
    lines = ['"""3DC physiology measured by `python benchmarks/measure_3dc.py` (generated; do not edit).',
             "",
             "Participants %s of the shared 3DC recordings (1000 Hz, int16 counts), channels %s,"
             % (",".join(map(str, summ["participants"])), ",".join(map(str, channels))),
             "both blocks. Patterns are log(steady window RMS / rest RMS) per active class",
             "(open, grasp, wrist_flexion, wrist_extension) x channel; scalars give the",
             "median, min and max over participants (units in the key: _ms, _hz, _log_sd",
             "natural-log standard deviations, _frac fractions).",
             '"""', "", "MEASURED = {"]
    for k in sorted(summ):
        lines.append("    %r: %s," % (k, json.dumps(summ[k])))
    lines.append("}")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=DEFAULT_DATA, help="3DC folder (default %(default)s)")
    ap.add_argument("--channels", default="0,3,7", help="3DC channels (default %(default)s)")
    ap.add_argument("--out", default=os.path.join(ROOT, "hal_sim", "calibration.py"))
    ap.add_argument("--json", action="store_true", help="last line: the summary as JSON")
    a = ap.parse_args(argv)
    if not participants(a.data):
        print("measure_3dc: error: no 3DC recordings in %s" % a.data, file=sys.stderr)
        return 2
    try:
        chans = tuple(int(c) for c in a.channels.split(","))
    except ValueError:
        print("measure_3dc: error: --channels must be a list like 0,3,7", file=sys.stderr)
        return 2
    summ = summarize(measure(a.data, chans))
    write_module(a.out, summ, chans, a.data)
    for k in SCALARS:
        v = summ[k]
        print("%-20s median %8.3f  range %8.3f .. %8.3f" % (k, v["median"], v["min"], v["max"]))
    print("pattern (log RMS / rest), mean over participants:", summ["pattern_log_mean"])
    print("written %s" % a.out)
    if a.json:
        print(json.dumps(summ))
    return 0


if __name__ == "__main__":
    sys.exit(main())
