"""`trainer fit`: recordings -> weights module -> figures, as named steps.

`run_fit` reads top to bottom:
  1. `check_options`; `fit_data.load_inputs`: TRAIN (and TEST) recordings,
     which must agree on channels, rate, ADC range and classes;
  2. `fit_data.cut_training`: windows by the device's definition (training
     drops windows within `trim_ms` of a run's start and `trim_end_ms` of its
     end), feature parameters, validation groups (repetitions, else recordings);
     `fit_data.choose_channels`: the channels (fixed, or auto:K) and the
     transformed integer features u; z = (u - mean) / std of the training
     windows, clamped like the device's Q12 inputs (`fit_data.normalise`);
  3. `fit_model.choose_epochs`: early stopping (by default cross-validated,
     each repetition held out in turn);
  4. `fit_blocks.quality_limits`, then `choose_model`: the control calibration
     per model kind (`fit_blocks.choose_control`) picks net or LDA;
  5. `fit_model.build`: the chosen model on all training windows, quantised
     (`trainer.export`); the calibrated control and plausibility blocks added;
  6. `fit_score`: the scored windows, the device's own integer kernel
     (`device.dsp.network.mlp`) on them in-process, and the weights module written
     atomically and read back.
`run_fit_select` runs it per candidate (feature set, hidden width). `trainer
refit` reuses the training-set, block and output steps.

eval: `trainer.evaluate` (no torch), which also holds what fit and eval share.
"""

import functools
import os
import shutil
import tempfile
import time

import numpy as np

from device import config
from trainer import export, fit_blocks, fit_data, fit_model, fit_score, metrics, model
from trainer.evaluate import FitError, log, report_text  # noqa: F401  (trainer.fit's public names)

WINDOW = config.WINDOW          # default window (samples)
HOP = config.HOP                # default hop (samples)
# Training keeps the onset ramps (0 ms dropped at a run's start; the windows before
# the user's EMG onset are fitted as rest, ONSET_LABELS below): on the 3DC
# TRAIN files only (leave one repetition out, 12 participants, channels 0,3,7,
# calibrated control) the mean calibration cost fell from 3.67 (250 ms dropped
# at both ends) to 2.75, correct within 500 ms 0.48 -> 0.66 at the same
# wrong-first rate (0.03). Dropping 250 ms at the end as well (where the user
# already relaxes under the gesture's label) scored the same (participants 1-9:
# summed cost 28.5 vs 28.8) and keeps relaxing windows out of the movement classes.
TRIM_MS = 0.0                   # training drops windows within this of a run's start (ms)
TRIM_END_MS = 250.0             # ... and within this of its end (ms)
FEATURE_SET = "td3"
FEATURE_ALIASES = {"td": "td3", "fd": "fd8"}   # the paper's two pipelines
TRANSFORM = "log2"
# Amplitude augmentation (gains 0.7, 1.4 added to training) measured the same
# way: mean cost no better (p01, p04, p09-p11 worse), so it is off by default.
AUGMENT = ()                            # amplitude gains added to training (log2 features)
# The model is fitted to labels that follow the user's muscles: movement windows
# before the EMG onset (`trainer.online`'s rule) are rest EMG and fitted as rest
# (`fit_data.with_onset_labels`); everything else keeps the prompt's labels.
# Measured the same way (3DC TRAIN files, 12 participants): mean calibration
# cost 11.58 -> 11.45 (6 lower, 6 higher), so it is on.
ONSET_LABELS = True

# --- fit ---
VALIDATION = ("folds", "last", "none")
MODELS = ("auto", "net", "lda")     # auto: the lower cross-validated control cost wins


def check_options(feature_set, transform, model_kind, validation, window, hop, max_epochs, out):
    """FitError naming the first option of `run_fit` out of its range."""
    if feature_set not in config.FEATURE_SETS:
        raise FitError("unknown feature set %r (known: %s)" % (feature_set, ", ".join(config.FEATURE_SETS)))
    if transform not in config.INPUT_TRANSFORMS:
        raise FitError("unknown transform %r (known: %s)" % (transform, ", ".join(config.INPUT_TRANSFORMS)))
    if model_kind not in MODELS:
        raise FitError("model must be one of %s, got %r" % (", ".join(MODELS), model_kind))
    if validation not in VALIDATION:
        raise FitError("validation must be one of %s, got %r" % (", ".join(VALIDATION), validation))
    if not (2 <= window <= config.MAX_WINDOW and 1 <= hop <= window):
        raise FitError("window must be 2..%d and hop 1..window samples, got %d/%d"
                       % (config.MAX_WINDOW, window, hop))
    if max_epochs < model.CHECK_EVERY:
        raise FitError("--max-epochs must be >= %d, got %d" % (model.CHECK_EVERY, max_epochs))
    fit_score.check_out(out)


def choose_model(ts, build, model_kind, calibrate):
    """(kind, calibration or None, streams or None): with the calibration (asked
    for, and possible on `ts`), the kind of `model_kind` ("auto": net or lda)
    with the lower cross-validated control cost; else "lda" if asked, else "net"."""
    if calibrate and fit_blocks.can_calibrate(ts):
        return fit_blocks.choose_control(ts, build, fit_model.KINDS if model_kind == "auto" else (model_kind,))
    return ("lda" if model_kind == "lda" else "net"), None, None


def fit_header(ts, qm, kind, epochs, seed, calibration):
    """The weights module's header: what it was trained on and how."""
    names = ",".join(ts.ref.channel_names[c] for c in ts.chs)
    text = ("Trained on %s; electrodes %s (%s); %d Hz, window %d, hop %d samples;\n"
            "features %s, transform %s; %d-%d-%d network%s, %d epochs, seed %d."
            % (", ".join(r.name for r in ts.recs), ",".join(map(str, ts.chs)), names,
               int(round(ts.ref.fs)), ts.window, ts.hop, ts.feature_set, ts.transform, qm.n_in,
               qm.n_hidden, qm.n_out, " (LDA discriminants)" if kind == "lda" else "", epochs, seed))
    return text + (fit_score.control_header(calibration, "the training data") if calibration else "")


def describe(inputs, ts, net, epochs, sc):
    """The result's description of the fit (what `report_text` and --json show)."""
    return {"train": [r.path for r in inputs.train], "test": [r.path for r in inputs.test],
            "channels": list(ts.chs), "channel_names": [ts.ref.channel_names[c] for c in ts.chs],
            "channel_selection": ts.selection, "fs": ts.ref.fs, "window": ts.window, "hop": ts.hop,
            "feature_set": ts.feature_set, "transform": ts.transform, "class_names": ts.class_names,
            "seed": net.seed, "trim_ms": ts.trim_ms, "trim_end_ms": ts.trim_end_ms,
            "hidden": net.hidden, "optimizer": net.optimizer, "weight_decay": net.weight_decay,
            "n_train": int(len(ts.win)), "validation": epochs.description,
            "n_test": int(len(sc.y)) if inputs.test else 0, "n_evaluated": int(len(sc.y)),
            "evaluated_on": sc.name, "epochs": int(epochs.n), "early_stopping_accuracy": epochs.val_accuracy,
            "gain": inputs.gain}


def run_fit(train, test=(), out=None, channels="all", window=WINDOW, hop=HOP, seed=0,
            trim_ms=TRIM_MS, trim_end_ms=TRIM_END_MS, feature_set=FEATURE_SET, transform=TRANSFORM,
            hidden=model.HIDDEN, optimizer=model.OPTIMIZER, lr=model.LR,
            weight_decay=model.WEIGHT_DECAY, max_epochs=model.MAX_EPOCHS,
            patience=model.PATIENCE, validation="folds", plot=None, progress=False,
            calibrate=True, augment=AUGMENT, model_kind="auto", onset_labels=ONSET_LABELS):
    """Train, quantise, evaluate and (if `out`) write the weights module. Returns
    the result dict (the `--json` object).

    validation: "folds" = cross-validated early stopping, leave one repetition
    (or recording) out in turn, epoch count = best mean validation accuracy;
    "last" = hold out the last repetition (or recording), early stopping on its
    loss; "none" = `max_epochs` epochs. The final net is then trained on all
    training windows for that many epochs. Scored: see `trainer.fit_score`."""
    t0 = time.perf_counter()
    check_options(feature_set, transform, model_kind, validation, window, hop, max_epochs, out)
    net = fit_model.NetOptions(hidden, seed, optimizer, lr, weight_decay, max_epochs, patience,
                               progress, augment)
    inputs = fit_data.load_inputs(train, test, channels)
    ts = fit_data.choose_channels(fit_data.cut_training(inputs, window, hop, trim_ms, trim_end_ms,
                                                        feature_set, transform, validation != "none"),
                                  inputs.spec)
    if onset_labels:
        ts = fit_data.with_onset_labels(ts)
    t_train = time.perf_counter()
    epochs = fit_model.choose_epochs(ts, validation, net)
    train_seconds = time.perf_counter() - t_train
    quality, quality_report = fit_blocks.quality_limits(ts)
    build = functools.partial(fit_model.build, ts, fit_model.meta(ts, inputs.gain, quality), epochs.n, net)
    kind, calibration, streams = choose_model(ts, build, model_kind, calibrate)
    t_train = time.perf_counter()
    final = build(np.ones(len(ts.y), dtype=bool), kind)
    train_seconds += time.perf_counter() - t_train
    qm, plausible_report = fit_blocks.with_plausible(ts, fit_blocks.with_fit_control(final.qm, calibration))
    sc = fit_score.scored_windows(ts, inputs.test, build, kind, final._replace(qm=qm))
    result = dict(describe(inputs, ts, net, epochs, sc), calibration=calibration, model=kind,
                  signal_quality=quality_report, plausibility=plausible_report)
    if out:
        result["sha256"] = fit_score.write_module(out, qm, fit_header(ts, qm, kind, epochs.n, seed, calibration))
        result["out"] = os.fspath(out)
    result["checksum"] = "0x%08x" % qm.fields["CHECKSUM"]
    mod = export.load_weights_module(out) if inputs.test and out else fit_score.unsaved(sc.model.qm)
    result.update(fit_score.figures(sc, mod, ts.transform, ts.class_names))
    if plot:
        result["plot"] = plot_confusion(result, plot)
    result["train_seconds"] = train_seconds
    result["fit_seconds"] = time.perf_counter() - t0
    return result


def plot_confusion(r, plot):
    """Write the device net's confusion matrix of result `r` to the PNG `plot`; its path."""
    ev = r["evaluated_on"]
    metrics.plot_confusion(r["%s_confusion_device" % ev], r["class_names"], plot,
                           "device net, %s windows (%.1f%%)" % (ev, 100 * r["%s_accuracy_device" % ev]))
    return os.fspath(plot)


# --- per-user model selection (training data only) ---
#: The paper's pipeline first: on equal cross-validated cost it wins.
PAPER = ("td3", model.HIDDEN)


def parse_candidates(spec):
    """"td3:10,hudgins4:20" -> (("td3", 10), ("hudgins4", 20)); ValueError on bad text."""
    out = []
    for part in spec.split(","):
        fs, sep, h = part.strip().partition(":")
        fs = FEATURE_ALIASES.get(fs, fs)
        if not sep or fs not in config.FEATURE_SETS or not h.isdigit() or not 1 <= int(h) <= 64:
            raise ValueError("--select %r: each candidate is FEATURES:HIDDEN, FEATURES one of %s, "
                             "HIDDEN 1..64" % (spec, ", ".join(sorted(config.FEATURE_SETS))))
        if (fs, int(h)) not in out:
            out.append((fs, int(h)))
    return tuple(out)


def run_fit_select(train, test=(), out=None, candidates=(), plot=None, **kw):
    """`run_fit` for each (feature_set, hidden) of `candidates`; the lowest
    cross-validated control cost on the TRAIN data (`calibration["cv_cost"]`,
    leave one repetition out; ties go to the earlier candidate) is written to
    `out` and returned, with `selection` naming every candidate's cost. Test
    figures are computed for each but never compared. No candidates: `run_fit`."""
    if not candidates:
        return run_fit(train, test, out, plot=plot, **kw)
    res, costs = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i, (fs, h) in enumerate(candidates):
            o = os.path.join(tmp, "c%d.py" % i) if out else None
            r = run_fit(train, test, o, feature_set=fs, hidden=h, **kw)
            if not r.get("calibration"):
                raise FitError("--select needs the control calibration (a rest class and repetitions "
                               "in TRAIN, no --no-calibration)")
            res.append(r)
            costs.append(r["calibration"]["cv_cost"])
            log("candidate %s:%d: cross-validated control cost %.3f" % (fs, h, costs[-1]))
        best = min(range(len(candidates)), key=lambda i: (costs[i], i))
        r = res[best]
        if out:
            shutil.copyfile(r["out"], out)
            r["out"] = os.fspath(out)
    names = ["%s:%d" % c for c in candidates]
    r["selection"] = {"candidates": names, "cv_cost": costs, "chosen": names[best],
                      "paper_cv_cost": costs[names.index("%s:%d" % PAPER)] if "%s:%d" % PAPER in names else None}
    if plot:
        r["plot"] = plot_confusion(r, plot)
    return r
