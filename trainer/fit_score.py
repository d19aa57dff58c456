"""The fit's last steps: the scored windows, the figures of the float net, the
device kernel and the LDA on them, and the weights module written and read back.

Scored: every window of the TEST recordings; without them, every window of
the last validation group, by models trained without it (`validation_*`
figures); with neither, the training windows themselves (`train_*`).
"""

import hashlib
import os
from dataclasses import dataclass

import numpy as np

from device import model as dmodel
from trainer import export, features, metrics, model, windows
from trainer.evaluate import FitError, _FieldModule, device_predict, log
from trainer.fit_data import normalise

TAGS = ("float", "device", "lda")   # the predictions scored, as named in the figures


@dataclass
class Scored:
    """The windows a fit is scored on and the model that scores them."""
    name: str               # "test", "validation" or "train"
    feats: np.ndarray       # integer features [W, F]
    y: np.ndarray           # class index [W]
    model: object           # fit_model.Built


def scored_windows(ts, test_recs, build, kind, final):
    """`Scored` for the training set `ts`: the TEST recordings `test_recs` by
    `final` (a Built); else the last validation group by `build(sel, kind)`
    without it; else the training windows by `final`."""
    if test_recs:
        win = windows.cut_all(test_recs, ts.window, ts.hop, 0.0)
        if len(win) == 0:
            raise FitError("the TEST recordings give no windows of %d samples" % ts.window)
        return Scored("test", ts.features(test_recs, win), win.labels, final)
    if ts.groups is not None:
        last = ts.groups.max()
        every = windows.cut_all(ts.recs, ts.window, ts.hop, 0.0)
        g = every.repetition if ts.group_kind == "repetition" else every.recording
        win = every.select(g == last)
        log("no TEST data: scoring every window of %s %d with nets trained without it"
            % (ts.group_kind, last))
        return Scored("validation", ts.features(ts.recs, win), win.labels, build(ts.groups != last, kind))
    return Scored("train", ts.features(ts.recs, ts.win), ts.y, final)


def check_device(mod, feats, pred_emul):
    """Classes of `feats` [W, F] by the device's own kernel on the weights
    module `mod`; RuntimeError where they differ from the integer emulation's
    `pred_emul` (export.QuantModel.predict)."""
    pred_dev, _ = device_predict(mod, feats)
    mismatch = int((pred_dev != pred_emul).sum())
    if mismatch:
        raise RuntimeError("integer emulation and device kernel disagree on %d of %d windows"
                           % (mismatch, len(pred_dev)))
    return pred_dev


def figures(sc, mod, transform, class_names):
    """Accuracy, balanced accuracy, recall and confusion of the float net, the
    device kernel (on the module `mod`, checked against the emulation) and the
    LDA on the scored windows `sc`, keyed "<name>_<figure>_<tag>", and their
    float/device agreement."""
    b = sc.model
    z = normalise(features.transform(sc.feats, transform), b.mean, b.std)
    pred = {"float": np.argmax(model.forward_numpy(b.layers, z), axis=1),
            "device": check_device(mod, sc.feats, b.qm.predict(sc.feats)[0]),
            "lda": b.lda.predict(z)}
    out = {"agreement": float(np.mean(pred["float"] == pred["device"]))}
    for tag in TAGS:
        s = metrics.scores(sc.y, pred[tag], class_names)
        for key in ("accuracy", "balanced_accuracy", "recall", "confusion"):
            out["%s_%s_%s" % (sc.name, key, tag)] = s[key]
    for tag in TAGS:
        out.setdefault("test_accuracy_" + tag, None)
    return out


def unsaved(qm):
    """The fields of `qm` as a weights module the device loads, without a file."""
    return _FieldModule(qm.fields)


def check_out(out, error=FitError):
    """`error` unless the folder of the weights module `out` (None: no file) exists."""
    if out and not os.path.isdir(os.path.dirname(os.path.abspath(out))):
        raise error("--out %s: folder %s does not exist" % (out, os.path.dirname(os.path.abspath(out))))


def write_module(out, qm, header):
    """Write `qm` to the weights module `out` (atomically) and read it back
    through the device's loader (WeightsError if it is not valid); its sha256."""
    export.write_weights_module(out, qm, header=header)
    dmodel.load_model(export.load_weights_module(out))
    with open(out, "rb") as fh:
        return hashlib.sha256(fh.read()).hexdigest()


def control_header(calibration, where):
    """The header lines naming the calibrated control, onset evidence and speed levels."""
    c = calibration
    return ("\ncontrol calibrated on %s (%s): VOTE_N %d, ONSET_K %d,\nCONF_MIN_Q14 %s, REST_GATE_Q4 %s"
            ", ONSET_Q14 %d,\nspeed levels (rest, per class) %s Q4."
            % (where, c["folds"], c["vote_n"], c["onset_k"], tuple(c["conf_q14"]), tuple(c["rest_gate_q4"]),
               c["onset_q14"], c["speed_levels_q4"]))
