"""`trainer fit` and `trainer eval`: recordings -> weights module -> figures.

fit: load TRAIN (and TEST) recordings, which must agree on channels, rate,
ADC range and classes; cut windows by the device's definition (training drops
windows within `trim_ms` of a run's edge, evaluation keeps every window);
compute the device's integer features (`trainer.features`) and input
transform; normalise z = (u - mean) / std with mean/std of the training
windows (z clamped like the device's Q12 inputs); choose the epoch count by
early stopping on validation data split by repetition (by default
cross-validated: each repetition held out in turn; see `run_fit`), then train
on all training windows for that many epochs; fit an LDA on the same windows;
quantise (`trainer.export`), run the device's own integer kernel
(`device.network.mlp`) on the test windows in-process, and write the weights
module atomically.

eval: score an existing weights module on recordings with the device kernel.
"""

import hashlib
import json
import os
import sys
import time
from array import array

import numpy as np

from device import config, network
from device import model as dmodel
from trainer import channels as chsel
from device import hand_config
from trainer import calibrate as calib
from trainer import export, features, lda, metrics, model, windows
from trainer.recording import RecordingError, load_recordings

WINDOW = config.WINDOW          # default window (samples)
HOP = config.HOP                # default hop (samples)
# Training keeps the onset ramps (0 ms dropped at a run's start): on the 3DC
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
Z_MAX = config.Z_CLAMP / config.Z_ONE   # the device clamps normalised inputs here
# Amplitude augmentation (gains 0.7, 1.4 added to training) measured the same
# way: mean cost no better (p01, p04, p09-p11 worse), so it is off by default.
AUGMENT = ()                            # amplitude gains added to training (log2 features)
STD_FLOOR = (1 << 20) / 32767.0         # smallest std the device's MUL (int16, Q20/std) holds


class FitError(Exception):
    """A user-facing problem with the inputs or options of fit/eval."""


def log(msg):
    print(msg, file=sys.stderr, flush=True)


# --- inputs ---
def _load(paths, role):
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
                raise FitError("recordings disagree on %s: %s has %r, %s has %r"
                               % (name, ref.path, get(ref), r.path, get(r)))
    if ref.fs != round(ref.fs):
        raise FitError("%s: fs %r Hz is not a whole number (the weights store FS in Hz as an integer)"
                       % (ref.path, ref.fs))
    return ref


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


def normaliser(u):
    """(mean, std) of transformed features u [W, F]; std floored at STD_FLOOR."""
    u = np.asarray(u, dtype=np.float64)
    return u.mean(axis=0), np.maximum(u.std(axis=0), STD_FLOOR)


def normalise(u, mean, std):
    """z = (u - mean) / std clamped to the device's Q12 input range."""
    return np.clip((np.asarray(u, dtype=np.float64) - mean) / std, -Z_MAX, Z_MAX)


def device_predict(mod, feats):
    """Class and Q14 confidence of every row of `feats` by the device's own
    integer kernel (`device.network.mlp`, pure Python) on the loaded module."""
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


def _sha256(path):
    with open(path, "rb") as fh:
        return hashlib.sha256(fh.read()).hexdigest()


# --- fit ---
VALIDATION = ("folds", "last", "none")
MODELS = ("auto", "net", "lda")     # auto: the lower cross-validated control cost wins


def run_fit(train, test=(), out=None, channels="all", window=WINDOW, hop=HOP, seed=0,
            trim_ms=TRIM_MS, trim_end_ms=TRIM_END_MS, feature_set=FEATURE_SET, transform=TRANSFORM,
            hidden=model.HIDDEN, optimizer=model.OPTIMIZER, lr=model.LR,
            weight_decay=model.WEIGHT_DECAY, max_epochs=model.MAX_EPOCHS,
            patience=model.PATIENCE, validation="folds", plot=None, progress=False,
            calibrate=True, augment=AUGMENT, model_kind="auto"):
    """Train, quantise, evaluate and (if `out`) write the weights module. Returns
    the result dict (the `--json` object).

    validation: "folds" = cross-validated early stopping, leave one repetition
    (or recording) out in turn, epoch count = best mean validation accuracy;
    "last" = hold out the last repetition (or recording), early stopping on its
    loss; "none" = `max_epochs` epochs. The final net is then trained on all
    training windows for that many epochs.

    Scored: every window of `test`; without test data, every window of the
    last validation group (repetition or recording), by a net, quantised net
    and LDA trained the same way on the other groups only (`validation_*`
    figures); with neither, the training windows themselves (`train_*`)."""
    t0 = time.perf_counter()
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
    if out and not os.path.isdir(os.path.dirname(os.path.abspath(out))):
        raise FitError("--out %s: folder %s does not exist" % (out, os.path.dirname(os.path.abspath(out))))
    tr_recs = _load(train, "TRAIN")
    te_recs = _load(test, "TEST") if test else []
    ref = common_format(tr_recs + te_recs)
    class_names = list(ref.class_names)
    k = len(class_names)
    try:
        spec = chsel.parse(channels, ref.channel_names)
    except ValueError as e:
        raise FitError(str(e)) from None
    per = config.FEATURES_PER_CHANNEL[feature_set]
    for r in tr_recs + te_recs:
        log("  " + r.describe())

    win_tr = windows.cut_all(tr_recs, window, hop, trim_ms, trim_end_ms)
    if len(win_tr) == 0:
        raise FitError("the TRAIN recordings give no windows of %d samples" % window)
    y_tr = win_tr.labels
    # all-channel parameters; fd8 chooses its bins on the training windows
    params_all = features.fit_params(feature_set, [(r.emg, win_tr.starts[win_tr.recording == i])
                                                   for i, r in enumerate(tr_recs)],
                                     window, ref.adc_min, ref.adc_max)
    params = params_all
    groups, group_kind = (None, None)
    if validation != "none" or spec.auto:
        groups, group_kind = validation_groups(win_tr, tr_recs)

    selection = None
    if spec.auto:
        u_all = features.transform(extract(tr_recs, win_tr, list(range(ref.n_channels)), window,
                                           feature_set, params, ref.adc_min, ref.adc_max), transform)
        chs, steps = chsel.greedy(u_all, per, y_tr, groups, spec.auto, k)
        selection = {"method": "greedy forward selection, LDA accuracy, leave one %s out"
                     % group_kind,
                     "steps": [{"channel": c, "name": ref.channel_names[c], "val_accuracy": a}
                               for c, a in steps]}
        log("channels auto:%d -> %s (%s)" % (spec.auto, ",".join(map(str, chs)), ", ".join(
            "+%d %.1f%%" % (c, 100 * a) for c, a in steps)))
        u_tr = u_all[:, chsel.columns(chs, per)]
        params = features.subset_params(feature_set, params_all, chs)
    else:
        chs = spec.fixed
        params = features.subset_params(feature_set, params_all, chs)
        u_tr = features.transform(extract(tr_recs, win_tr, chs, window, feature_set, params,
                                          ref.adc_min, ref.adc_max), transform)
    mean, std = normaliser(u_tr)        # for choosing the epoch count
    z_tr = normalise(u_tr, mean, std)
    log("windows: %d train, %d trimmed at run edges (%g ms start, %g ms end), %d runs shorter "
        "than the window, %d unlabelled samples" % (len(win_tr), win_tr.trimmed, trim_ms,
                                                    trim_end_ms, win_tr.short_runs,
                                   win_tr.unlabelled_samples))

    t_train = time.perf_counter()
    kw = dict(hidden=hidden, seed=seed, optimizer=optimizer, lr=lr, weight_decay=weight_decay)
    val_acc = None
    if validation == "folds":
        epochs, curve = model.cv_epochs(z_tr, y_tr, groups, k, "accuracy", progress=progress,
                                        max_epochs=max_epochs, **kw)
        val_acc = dict((e, a) for e, _, a in curve)[epochs]
        val_desc = "cross-validated, leave one %s out (%d folds)" % (group_kind, len(np.unique(groups)))
    elif validation == "last":
        va = groups == groups.max()
        r = model.train(z_tr[~va], y_tr[~va], k, z_tr[va], y_tr[va], max_epochs=max_epochs,
                        patience=patience, progress=progress, **kw)
        epochs, val_acc = r.epochs, r.val_accuracy
        val_desc = "last %s held out (%d windows)" % (group_kind, int(va.sum()))
    else:
        epochs, val_desc = max_epochs, "none (fixed epochs)"
    if val_acc is not None:
        log("early stopping (%s): %d epochs, validation accuracy %.2f%%"
            % (val_desc, epochs, 100 * val_acc))
    meta = {"channels": list(chs), "electrodes": list(chs), "n_channels": len(chs),
            "fs": int(round(ref.fs)), "window": window, "hop": hop, "adc_min": ref.adc_min,
            "adc_max": ref.adc_max, "feature_set": feature_set, "feature_params": params,
            "transform": transform, "class_names": class_names}

    def build(sel, kind="net"):
        """(float layers, mean, std, LDA, quantised model) trained on the training
        windows `sel`; kind "net" = the paper's network, "lda" = the LDA's
        discriminants through the same integer kernel (`lda.as_network`)."""
        mu, sd = normaliser(u_tr[sel])
        z = normalise(u_tr[sel], mu, sd)
        if kind == "lda":
            base_ = lda.LDA().fit(z, y_tr[sel], k)
            arrays = lda.as_network(base_, z)
            qm_ = export.quantize(*arrays, mu, sd, dict(meta, u_max=u_tr[sel].max(axis=0)))
            return arrays, mu, sd, base_, qm_
        za, ya = z, y_tr[sel]
        if augment and transform == "log2":     # the user's effort is never the same twice
            za = np.concatenate([z] + [normalise(np.maximum(0, u_tr[sel] + features.gain_shift_q8(
                feature_set, len(chs), g)), mu, sd) for g in augment])
            ya = np.tile(y_tr[sel], 1 + len(augment))
        net = model.train(za, ya, k, max_epochs=epochs, progress=progress, **kw).net
        qm = export.quantize(*net.arrays(), mu, sd, dict(meta, u_max=u_tr[sel].max(axis=0)))
        return net.arrays(), mu, sd, lda.LDA().fit(z, y_tr[sel], k), qm

    kind = "net"
    weights, mean, std, base, qm = build(np.ones(len(y_tr), dtype=bool))
    train_seconds = time.perf_counter() - t_train

    # the user's control (rest gate, confidence thresholds, smoothing), chosen
    # by cross-validation over the validation groups of the training data
    calibration = None
    if calibrate and groups is not None and hand_config.REST_NAME in class_names:
        t_cal = time.perf_counter()
        rest_i = class_names.index(hand_config.REST_NAME)
        defaults = (hand_config.VOTE_N, hand_config.ONSET_K, hand_config.CONF_MIN_Q14)
        kinds = ("net", "lda") if model_kind == "auto" else (model_kind,)
        found = {}
        for kd in kinds:
            st_ = calib.oof_streams(tr_recs, chs, window, hop, feature_set, params, transform,
                                    group_kind, lambda g: build(groups != g, kd)[4], k, rest_i,
                                    ref.fs)
            found[kd] = (calib.search(st_, defaults), st_)
        kind = min(kinds, key=lambda kd: (found[kd][0]["cv_cost"], kd != "net"))
        calibration, st = found[kind]
        calibration["model"] = kind
        calibration["model_cv_cost"] = {kd: found[kd][0]["cv_cost"] for kd in kinds}
        if kind != "net":
            weights, mean, std, base, qm = build(np.ones(len(y_tr), dtype=bool), kind)
        gate = calib.final_gate(st, calibration["gate_mult"])
        calibration["rest_gate_q4"] = list(gate)
        calibration["folds"] = "leave one %s out (%d folds)" % (group_kind, len(np.unique(groups)))
        calibration["seconds"] = time.perf_counter() - t_cal
        qm = export.with_control(qm, calibration["vote_n"], calibration["onset_k"],
                                 calibration["conf_q14"], gate)
        log("control calibration (%s): %s" % (calibration["folds"], calibration_text(calibration)))
    elif model_kind == "lda":
        kind = "lda"
        weights, mean, std, base, qm = build(np.ones(len(y_tr), dtype=bool), kind)

    # scored windows: every window of the TEST recordings; without TEST, every
    # window of the last validation group, scored by nets trained without it
    ev_model = (weights, mean, std, base, qm)
    if te_recs:
        win_ev = windows.cut_all(te_recs, window, hop, 0.0)
        if len(win_ev) == 0:
            raise FitError("the TEST recordings give no windows of %d samples" % window)
        f_ev = extract(te_recs, win_ev, chs, window, feature_set, params, ref.adc_min, ref.adc_max)
        y_ev = win_ev.labels
        ev_name = "test"
    elif groups is not None:
        last = groups.max()
        all_tr = windows.cut_all(tr_recs, window, hop, 0.0)
        g_all = all_tr.repetition if group_kind == "repetition" else all_tr.recording
        win_ev = all_tr.select(g_all == last)
        f_ev = extract(tr_recs, win_ev, chs, window, feature_set, params, ref.adc_min, ref.adc_max)
        y_ev = win_ev.labels
        ev_name = "validation"
        ev_model = build(groups != last, kind)
        log("no TEST data: scoring every window of %s %d with nets trained without it"
            % (group_kind, last))
    else:
        f_ev = extract(tr_recs, win_tr, chs, window, feature_set, params, ref.adc_min, ref.adc_max)
        y_ev = y_tr
        ev_name = "train"
    ev_weights, ev_mean, ev_std, ev_lda, ev_qm = ev_model
    z_ev = normalise(features.transform(f_ev, transform), ev_mean, ev_std)
    pred_float = np.argmax(model.forward_numpy(ev_weights, z_ev), axis=1)
    pred_emul, _ = ev_qm.predict(f_ev)
    pred_lda = ev_lda.predict(z_ev)

    result = {
        "train": [r.path for r in tr_recs], "test": [r.path for r in te_recs],
        "channels": list(chs), "channel_names": [ref.channel_names[c] for c in chs],
        "channel_selection": selection, "fs": ref.fs, "window": window, "hop": hop,
        "feature_set": feature_set, "transform": transform, "class_names": class_names,
        "seed": seed, "trim_ms": trim_ms, "trim_end_ms": trim_end_ms, "hidden": hidden, "optimizer": optimizer,
        "weight_decay": weight_decay, "n_train": int(len(win_tr)), "validation": val_desc,
        "n_test": int(len(y_ev)) if te_recs else 0, "n_evaluated": int(len(y_ev)),
        "evaluated_on": ev_name, "epochs": int(epochs), "early_stopping_accuracy": val_acc,
        "calibration": calibration, "model": kind,
    }
    if out:
        header = ("Trained on %s; electrodes %s (%s); %d Hz, window %d, hop %d samples;\n"
                  "features %s, transform %s; %d-%d-%d network%s, %d epochs, seed %d."
                  % (", ".join(r.name for r in tr_recs), ",".join(map(str, chs)),
                     ",".join(result["channel_names"]), int(round(ref.fs)), window, hop,
                     feature_set, transform, qm.n_in, qm.n_hidden, qm.n_out,
                     " (LDA discriminants)" if kind == "lda" else "", epochs, seed))
        if calibration:
            header += ("\ncontrol calibrated on the training data (%s): VOTE_N %d, ONSET_K %d,\n"
                       "CONF_MIN_Q14 %s, REST_GATE_Q4 %s."
                       % (calibration["folds"], calibration["vote_n"], calibration["onset_k"],
                          tuple(calibration["conf_q14"]), tuple(calibration["rest_gate_q4"])))
        export.write_weights_module(out, qm, header=header)
        dmodel.load_model(export.load_weights_module(out))    # the file reads back valid
        result["out"] = os.fspath(out)
        result["sha256"] = _sha256(out)
    result["checksum"] = "0x%08x" % qm.fields["CHECKSUM"]
    if te_recs and out:
        mod = export.load_weights_module(out)      # the file just written
    else:
        mod = _FieldModule(ev_qm.fields)
    pred_dev, _ = device_predict(mod, f_ev)
    mismatch = int((pred_dev != pred_emul).sum())
    if mismatch:
        raise RuntimeError("integer emulation and device kernel disagree on %d of %d windows"
                           % (mismatch, len(pred_dev)))
    for tag, pred in (("float", pred_float), ("device", pred_dev), ("lda", pred_lda)):
        sc = metrics.scores(y_ev, pred, class_names)
        result["%s_accuracy_%s" % (ev_name, tag)] = sc["accuracy"]
        result["%s_balanced_accuracy_%s" % (ev_name, tag)] = sc["balanced_accuracy"]
        result["%s_recall_%s" % (ev_name, tag)] = sc["recall"]
        result["%s_confusion_%s" % (ev_name, tag)] = sc["confusion"]
    result["agreement"] = float(np.mean(pred_float == pred_dev))
    for key in ("accuracy_float", "accuracy_device", "accuracy_lda"):
        result.setdefault("test_" + key, None)
    if plot:
        metrics.plot_confusion(result["%s_confusion_device" % ev_name], class_names, plot,
                               "device net, %s windows (%.1f%%)"
                               % (ev_name, 100 * result["%s_accuracy_device" % ev_name]))
        result["plot"] = os.fspath(plot)
    result["train_seconds"] = train_seconds
    result["fit_seconds"] = time.perf_counter() - t0
    return result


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
    recs = _load(data, "DATA")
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
    """One line: the chosen control and its cross-validated online scores beside
    hand_config's defaults and the raw classifier."""
    def sc(s):
        return ("rest onsets %.2f/min, wrong first %.2f, within 500 ms %.2f, steady %.3f"
                % (s["rest_onsets_per_min"] or 0, s["wrong_first"] or 0, s["within_500ms"] or 0,
                   s["steady_correct"] or 0))
    gate = ("rest gate %.1f x rest MAD %s Q4" % (c["gate_mult"], c["rest_gate_q4"])
            if c["rest_gate_q4"] else "no rest gate")
    costs = c.get("model_cv_cost", {})
    won = ("%s (cost %s)" % (c.get("model", "net"), ", ".join(
        "%s %.2f" % (kd, v) for kd, v in sorted(costs.items())))) if costs else c.get("model", "net")
    return ("model %s; VOTE_N %d, ONSET_K %d, confidence per class %s (Q14), %s; cross-validated: %s "
            "(cost %.2f) vs defaults %s (cost %.2f) vs raw %s (cost %.2f)"
            % (won, c["vote_n"], c["onset_k"], c["conf_q14"], gate, sc(c["cv"]), c["cv_cost"],
               sc(c["cv_defaults"]), c["cv_defaults_cost"], sc(c["cv_raw"]), c["cv_raw_cost"]))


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
            lines.append("control (calibrated on the training data, %s): %s"
                         % (r["calibration"]["folds"], calibration_text(r["calibration"])))
        else:
            lines.append("control: hand_config defaults (no calibration)")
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


# --- command line ---
def _cmd_fit(args):
    r = run_fit(args.train, args.test or (), args.out, channels=args.channels,
                window=args.window, hop=args.hop, seed=args.seed, trim_ms=TRIM_MS if args.trim_ms is None else args.trim_ms,
                trim_end_ms=(args.trim_end_ms if args.trim_end_ms is not None else
                             TRIM_END_MS if args.trim_ms is None else args.trim_ms),
                feature_set=args.features, transform=args.transform, hidden=args.hidden,
                optimizer=args.optimizer, lr=args.lr, weight_decay=args.weight_decay, max_epochs=args.max_epochs,
                patience=args.patience, validation=args.validation, plot=args.plot,
                progress=not args.quiet, calibrate=not args.no_calibration, model_kind=args.model)
    emit(r, args.json)
    return 0


def _cmd_eval(args):
    emit(run_eval(args.weights, args.data, plot=args.plot), args.json)
    return 0


def add_parser(subparsers):
    """Register `fit` and `eval` on an argparse subparsers object."""
    p = subparsers.add_parser("fit", help="train on recordings and write a weights module",
                              description="Train the device network on TRAIN recordings (files or "
                              "folders of .npz), evaluate on TEST, write the weights module.")
    p.add_argument("train", nargs="+", metavar="TRAIN", help="recording files or folders")
    p.add_argument("--test", nargs="+", metavar="TEST", help="recordings scored after the fit (every window)")
    p.add_argument("--out", required=True, metavar="FILE", help="weights module to write (e.g. device/weights.py)")
    p.add_argument("--channels", default="all", help="all | 0,3,7 | ch01,ch04 | auto:K (greedy, LDA on validation)")
    p.add_argument("--window", type=int, default=WINDOW, help="samples per window (default %(default)s)")
    p.add_argument("--hop", type=int, default=HOP, help="samples between windows (default %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default %(default)s)")
    p.add_argument("--trim-ms", type=float, default=None,
                   help="training drops windows within this many ms of a run's start and end "
                   "(default: %g ms at the start, %g ms at the end)" % (TRIM_MS, TRIM_END_MS))
    p.add_argument("--trim-end-ms", type=float, default=None,
                   help="... but this many ms at the end (default: --trim-ms if given)")
    p.add_argument("--features", default=FEATURE_SET, type=lambda v: FEATURE_ALIASES.get(v, v),
                   choices=sorted(config.FEATURE_SETS),
                   help="td3 (the paper's time domain, alias td), fd8 (frequency domain, alias fd) "
                        "or hudgins4 (default %(default)s)")
    p.add_argument("--transform", default=TRANSFORM, choices=config.INPUT_TRANSFORMS)
    p.add_argument("--hidden", type=int, default=model.HIDDEN, help="hidden units (default %(default)s)")
    p.add_argument("--optimizer", default=model.OPTIMIZER, choices=("lbfgs", "adam"),
                   help="full-batch L-BFGS or mini-batch Adam (default %(default)s)")
    p.add_argument("--lr", type=float, default=model.LR,
                   help="learning rate (default: 1.0 for L-BFGS, 0.01 for Adam)")
    p.add_argument("--weight-decay", type=float, default=model.WEIGHT_DECAY, help="default %(default)s")
    p.add_argument("--max-epochs", type=int, default=model.MAX_EPOCHS, help="default %(default)s")
    p.add_argument("--patience", type=int, default=model.PATIENCE, help="default %(default)s")
    p.add_argument("--validation", default="folds", choices=VALIDATION,
                   help="early stopping: folds = leave one repetition out in turn (default), "
                   "last = hold out the last repetition, none = --max-epochs epochs")
    p.add_argument("--model", default="auto", choices=MODELS,
                   help="net = the paper's network, lda = LDA through the same integer kernel, "
                   "auto = the lower cross-validated control cost (default)")
    p.add_argument("--no-calibration", action="store_true",
                   help="write no control calibration (the device uses hand_config's defaults)")
    p.add_argument("--plot", metavar="FILE", help="write the confusion matrix as a PNG")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object (last line)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_fit)

    e = subparsers.add_parser("eval", help="score a weights module on recordings",
                              description="Evaluate an existing weights module with the device's "
                              "integer kernel on every window of DATA.")
    e.add_argument("weights", metavar="WEIGHTS", help="weights module (.py)")
    e.add_argument("data", nargs="+", metavar="DATA", help="recording files or folders")
    e.add_argument("--plot", metavar="FILE", help="write the confusion matrix as a PNG")
    e.add_argument("--json", action="store_true", help="print the result as one JSON object (last line)")
    e.set_defaults(func=_cmd_eval)
