"""`trainer eval` and what fit and eval share, without torch: loading and
checking recordings, integer features of windows, the device kernel's
predictions, and the text/JSON report.

eval: score an existing weights module on recordings with the device kernel
(`device.dsp.network.mlp`, pure Python) on every window.
"""

import json
import os
import sys
import time
from array import array

import numpy as np

from device import config
from device.dsp import network
from device import model as dmodel
from trainer import export, features, metrics, windows
from trainer.recording import RecordingError, load_recordings


class FitError(Exception):
    """A user-facing problem with the inputs or options of fit/eval."""


def log(msg):
    print(msg, file=sys.stderr, flush=True)


# --- inputs ---
def load(paths, role):
    try:
        recs = load_recordings(paths)
    except RecordingError as e:
        raise FitError("%s data: %s" % (role, e)) from None
    if not recs:
        raise FitError("no %s recordings given" % role)
    return recs


def common_format(recs):
    """(n_channels, fs, adc_min, adc_max, class_names, channel_names) shared by
    all `recs`; FitError naming the first file that differs and the field."""
    ref = recs[0]
    fields = (("channels", lambda r: r.n_channels), ("fs (Hz)", lambda r: r.fs),
              ("ADC range", lambda r: (r.adc_min, r.adc_max)),
              ("class_names", lambda r: r.class_names),
              ("channel_names", lambda r: r.channel_names))
    for r in recs[1:]:
        for name, get in fields:
            if get(r) != get(ref):
                hint = ""
                if name == "class_names":
                    both = list(ref.class_names) + [c for c in r.class_names if c not in ref.class_names]
                    hint = ("; a file that lacks a gesture still needs the full class list: convert "
                            "every file with the same --classes %s" % ",".join(both))
                raise FitError("recordings disagree on %s: %s has %r, %s has %r%s"
                               % (name, ref.path, get(ref), r.path, get(r), hint))
    if ref.fs != round(ref.fs):
        raise FitError("%s: fs %r Hz is not a whole number (the weights store FS in Hz as an integer)"
                       % (ref.path, ref.fs))
    return ref


def common_gain(recs, role="TRAIN"):
    """The front-end gain (V/V, 0 = unknown) all `recs` were recorded at;
    FitError naming two files that differ (the weights say one gain: the
    board's jumper is set once, at fitting)."""
    ref = recs[0]
    for r in recs[1:]:
        if r.gain != ref.gain:
            raise FitError("%s recordings disagree on the front-end gain: %s was recorded at %g, %s at %g "
                           "(record them all at the gain set at fitting)" % (role, ref.path, ref.gain,
                                                                            r.path, r.gain))
    return ref.gain


def gain_mismatch(recs, gain, what):
    """Log one line per recording of `recs` made at another known front-end gain than `gain`."""
    for r in recs:
        if r.gain and gain and r.gain != gain:
            log("warning: %s was recorded at front-end gain %g, %s at %g: scored on a signal "
                "scaled x%.3g" % (r.path, r.gain, what, gain, r.gain / gain))


def extract(recs, win, chs, window, feature_set, params, adc_min, adc_max):
    """Integer features [W, len(chs) * per_channel] of windows `win` of `recs`."""
    per = config.FEATURES_PER_CHANNEL[feature_set]
    out = np.zeros((len(win), len(chs) * per), dtype=np.int64)
    for i, r in enumerate(recs):
        sel = win.recording == i
        if sel.any():
            out[sel] = features.extract(r.emg[:, chs], win.starts[sel], window, feature_set,
                                        adc_min, adc_max, params)
    return out


def device_predict(mod, feats):
    """Class and Q14 confidence of every row of `feats` by the device's own
    integer kernel (`device.dsp.network.mlp`, pure Python) on the loaded module."""
    m = dmodel.load_model(mod)
    f = array("i", bytes(4 * m.n_in))
    out = array("i", bytes(4 * (2 * m.n_out + 1)))
    cls = np.zeros(len(feats), dtype=np.int64)
    conf = np.zeros(len(feats), dtype=np.int64)
    for w, row in enumerate(np.asarray(feats, dtype=np.int64).tolist()):
        for i, v in enumerate(row):
            f[i] = v
        cls[w] = network.mlp(m, f, out)
        conf[w] = out[m.n_out]
    return cls, conf


class _FieldModule:
    """Attribute view of quantised fields (device kernel input without a file)."""

    def __init__(self, fields):
        self.__dict__.update(fields)
        self.__name__ = "<unsaved weights>"


# --- eval ---
def run_eval(weights_path, data, plot=None):
    """Score the weights module at `weights_path` on every window of `data`."""
    t0 = time.perf_counter()
    try:
        mod = export.load_weights_module(weights_path)
        m = dmodel.load_model(mod)
    except (OSError, dmodel.WeightsError) as e:
        raise FitError(str(e)) from None
    except Exception as e:           # not a weights module: syntax error, missing names, ...
        raise FitError("%s is not a valid weights module: %s: %s"
                       % (weights_path, type(e).__name__, e)) from None
    recs = load(data, "DATA")
    ref = common_format(recs)
    where = ref.path
    if int(round(ref.fs)) != m.fs:
        raise FitError("%s is sampled at %g Hz but the weights were trained for %d Hz" % (where, ref.fs, m.fs))
    if (ref.adc_min, ref.adc_max) != (m.adc_min, m.adc_max):
        raise FitError("%s has ADC range %d..%d but the weights expect %d..%d"
                       % (where, ref.adc_min, ref.adc_max, m.adc_min, m.adc_max))
    if max(m.electrodes) >= ref.n_channels:
        raise FitError("the weights read electrodes %s but %s has %d channels"
                       % (list(m.electrodes), where, ref.n_channels))
    if tuple(ref.class_names) != tuple(m.class_names):
        raise FitError("%s has classes %s but the weights predict %s"
                       % (where, list(ref.class_names), list(m.class_names)))
    gain_mismatch(recs, m.gain, "the weights were trained")
    chs = list(m.electrodes)
    win = windows.cut_all(recs, m.window, m.hop, 0.0)
    if len(win) == 0:
        raise FitError("the DATA recordings give no windows")
    f = extract(recs, win, chs, m.window, m.features, m.feature_params, m.adc_min, m.adc_max)
    pred, _ = device_predict(mod, f)
    class_names = list(m.class_names)
    s = metrics.scores(win.labels, pred, class_names)
    result = {"weights": os.fspath(weights_path), "data": [r.path for r in recs],
              "channels": chs, "channel_names": [ref.channel_names[c] for c in chs],
              "fs": m.fs, "window": m.window, "hop": m.hop, "class_names": class_names,
              "checksum": "0x%08x" % m.checksum, "n_test": int(len(win)),
              "evaluated_on": "test",
              "test_accuracy_device": s["accuracy"],
              "test_balanced_accuracy_device": s["balanced_accuracy"],
              "test_recall_device": s["recall"], "test_confusion_device": s["confusion"]}
    if plot:
        metrics.plot_confusion(s["confusion"], class_names, plot,
                               "device net (%.1f%%)" % (100 * s["accuracy"]))
        result["plot"] = os.fspath(plot)
    result["eval_seconds"] = time.perf_counter() - t0
    return result


# --- reports ---
def calibration_text(c):
    """One short line: the chosen control, its cross-validated cost beside the
    other model's, hand_config's control's and the raw classifier's (every
    score: --json)."""
    conf = [q / 16384.0 for q in c["conf_q14"]]
    gate = ("rest gate %.1f x rest MAD" % c["gate_mult"]) if c["rest_gate_q4"] else "no rest gate"
    kind = c.get("model", "net")
    others = ["%s %.2f" % kv for kv in sorted(c.get("model_cv_cost", {}).items()) if kv[0] != kind]
    onset = ("ONSET_K %d" % c["onset_k"] if not c.get("onset_q14")
             else "onset evidence %.2f" % (c["onset_q14"] / 16384.0))
    speed = ", proportional speed" if c.get("speed_levels_q4") else ""
    return ("model %s (cv cost %.2f; %sdefaults %.2f, raw %.2f); VOTE_N %d, %s, "
            "confidence %.2f-%.2f, %s%s"
            % (kind, c["cv_cost"], "".join(o + ", " for o in others), c["cv_defaults_cost"], c["cv_raw_cost"],
               c["vote_n"], onset, min(conf), max(conf), gate, speed))


def _pct(v):
    return "     -" if v is None else "%5.1f%%" % (100 * v)


def report_text(r):
    """Human-readable report of a fit or eval result."""
    ev = r.get("evaluated_on", "test")
    tags = [t for t in ("float", "device", "lda") if "%s_accuracy_%s" % (ev, t) in r]
    names = {"float": "float net", "device": "device net", "lda": "LDA"}
    lines = []
    if "epochs" in r:
        lines.append("channels %s (%s), %g Hz, window %d, hop %d; %d train windows, %d %s windows"
                     % (",".join(map(str, r["channels"])), ",".join(r["channel_names"]), r["fs"],
                        r["window"], r["hop"], r["n_train"], r["n_evaluated"], ev))
        lines.append("epochs %d (validation: %s%s), fit %.1f s (training %.1f s)"
                     % (r["epochs"], r["validation"], "" if r["early_stopping_accuracy"] is None else
                        ", accuracy %.1f%%" % (100 * r["early_stopping_accuracy"]),
                        r["fit_seconds"], r["train_seconds"]))
        if r.get("calibration"):
            lines.append("control (cross-validated on TRAIN): %s" % calibration_text(r["calibration"]))
        else:
            lines.append("control: hand_config defaults (no calibration)")
        if r.get("selection"):
            sel = r["selection"]
            lines.append("selected by cross-validated control cost on TRAIN: %s (%s)%s"
                         % (sel["chosen"], ", ".join("%s %.2f" % kv for kv in zip(sel["candidates"], sel["cv_cost"])),
                            "" if sel["paper_cv_cost"] is None else "; paper's td3:10 %.2f -> %.2f"
                            % (sel["paper_cv_cost"], min(sel["cv_cost"]))))
    else:
        lines.append("weights %s (checksum %s): channels %s, %d Hz, window %d, hop %d; %d windows"
                     % (r["weights"], r["checksum"], ",".join(map(str, r["channels"])), r["fs"],
                        r["window"], r["hop"], r["n_test"]))
    cls = r["class_names"]
    w = max(14, max(len(c) for c in cls) + 7)
    lines.append("")
    lines.append("%-*s %s" % (w, ev + " figures", " ".join("%10s" % names[t] for t in tags)))
    lines.append("%-*s %s" % (w, "accuracy", " ".join("%10s" % _pct(r["%s_accuracy_%s" % (ev, t)]) for t in tags)))
    lines.append("%-*s %s" % (w, "balanced", " ".join("%10s" % _pct(r["%s_balanced_accuracy_%s" % (ev, t)]) for t in tags)))
    for c in cls:
        lines.append("%-*s %s" % (w, "recall " + c,
                                  " ".join("%10s" % _pct(r["%s_recall_%s" % (ev, t)][c]) for t in tags)))
    if "agreement" in r:
        lines.append("float/device argmax agreement %.2f%%" % (100 * r["agreement"]))
    lines.append("")
    lines.append("confusion (device net, %s windows):" % ev)
    lines.append(metrics.confusion_text(r["%s_confusion_device" % ev], cls))
    if r.get("out"):
        lines.append("")
        lines.append("wrote %s (checksum %s, sha256 %s)" % (r["out"], r["checksum"], r["sha256"][:16]))
    if r.get("plot"):
        lines.append("confusion plot: %s" % r["plot"])
    return "\n".join(lines)


def emit(result, as_json):
    print(report_text(result))
    if as_json:
        print(json.dumps(result, sort_keys=True, default=_json_default))
    sys.stdout.flush()


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError("not JSON serialisable: %r" % type(o))


def _cmd_eval(args):
    emit(run_eval(args.weights, args.data, plot=args.plot), args.json)
    return 0


def add_parser(subparsers):
    """Register `eval` on an argparse subparsers object."""
    e = subparsers.add_parser("eval", help="score a weights module on recordings",
                              description="Evaluate an existing weights module with the device's "
                              "integer kernel on every window of DATA.")
    e.add_argument("weights", metavar="WEIGHTS", help="weights module (.py)")
    e.add_argument("data", nargs="+", metavar="DATA", help="recording files or folders")
    e.add_argument("--plot", metavar="FILE", help="write the confusion matrix as a PNG")
    e.add_argument("--json", action="store_true", help="print the result as one JSON object (last line)")
    e.set_defaults(func=_cmd_eval)
