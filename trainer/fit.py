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

eval: `trainer.evaluate` (no torch), which also holds what both share.
"""

import hashlib
import os
import shutil
import tempfile
import time

import numpy as np

from device import config
from device import model as dmodel
from trainer import channels as chsel
from device import hand_config
from trainer import calibrate as calib
from trainer import export, features, lda, metrics, model, windows
from trainer import quality as tquality
from trainer import plausible as tplausible
from trainer.evaluate import (FitError, _FieldModule, calibration_text, common_format, common_gain,  # noqa: F401
                              device_predict, emit, extract, gain_mismatch, load, log, report_text, run_eval)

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
    tr_recs = load(train, "TRAIN")
    te_recs = load(test, "TEST") if test else []
    ref = common_format(tr_recs + te_recs)
    gain = common_gain(tr_recs)
    gain_mismatch(te_recs, gain, "the TRAIN recordings")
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
            "transform": transform, "class_names": class_names, "gain": gain}
    # the user's signal-quality limits, from the training recording (trainer.quality)
    meta["quality"], quality_report = tquality.fit_limits(tr_recs, chs, window, hop, ref.fs, ref.adc_min, ref.adc_max)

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
        qm = export.with_onset(qm, calibration["onset_q14"])
        # proportional speed: the user's rest and typical contraction levels
        calibration["speed_levels_q4"] = calib.speed_levels(st)
        qm = export.with_speed(qm, calibration["speed_levels_q4"])
        log("control calibration: %s" % calibration_text(calibration))
    elif model_kind == "lda":
        kind = "lda"
        weights, mean, std, base, qm = build(np.ones(len(y_tr), dtype=bool), kind)

    # the user's plausibility limits and confidence floors, from the training recording
    # (trainer.plausible), for the network just chosen
    plaus_block, plausible_report = tplausible.fit_block(tr_recs, chs, qm.fields)
    qm = export.with_plausible(qm, plaus_block)
    log("plausibility: confidence floors %s, distance limits %s"
        % (tuple(plausible_report["plaus_conf_floor_q14"]), tuple(plausible_report["plaus_dist_max"])))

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
        "calibration": calibration, "model": kind, "signal_quality": quality_report, "gain": gain,
        "plausibility": plausible_report,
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
                       "CONF_MIN_Q14 %s, REST_GATE_Q4 %s, ONSET_Q14 %d,\n"
                       "speed levels (rest, per class) %s Q4."
                       % (calibration["folds"], calibration["vote_n"], calibration["onset_k"],
                          tuple(calibration["conf_q14"]), tuple(calibration["rest_gate_q4"]),
                          calibration["onset_q14"], calibration["speed_levels_q4"]))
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
        ev = r["evaluated_on"]
        metrics.plot_confusion(r["%s_confusion_device" % ev], r["class_names"], plot,
                               "device net, %s windows (%.1f%%)" % (ev, 100 * r["%s_accuracy_device" % ev]))
        r["plot"] = os.fspath(plot)
    return r


# --- command line ---
def _select_arg(v):
    import argparse
    try:
        return parse_candidates(v)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _cmd_fit(args):
    sel = args.select or ()
    feat = {} if sel else dict(feature_set=args.features, hidden=args.hidden)
    with tempfile.TemporaryDirectory(prefix="myohand_fit_") as tmp:
        train, test = args.train, args.test or ()
        if args.board:          # the board-fitting step (trainer.board_fit): checks, resampling
            from trainer import board_fit
            train, test = board_fit.prepare(train, test, args.board, args.channels, tmp)
        r = run_fit_select(train, test, args.out, channels=args.channels,
                    window=args.window, hop=args.hop, seed=args.seed, trim_ms=TRIM_MS if args.trim_ms is None else args.trim_ms,
                    trim_end_ms=(args.trim_end_ms if args.trim_end_ms is not None else
                                 TRIM_END_MS if args.trim_ms is None else args.trim_ms),
                    transform=args.transform, **feat,
                    optimizer=args.optimizer, lr=args.lr, weight_decay=args.weight_decay, max_epochs=args.max_epochs,
                    patience=args.patience, validation=args.validation, plot=args.plot,
                    progress=not args.quiet and _tty(), calibrate=not args.no_calibration, model_kind=args.model,
                    candidates=sel)
    _emit_fit(r, args)
    return 0


def _tty():
    """Progress bars only on a terminal (in a log they are one long line)."""
    import sys
    return hasattr(sys.stderr, "isatty") and sys.stderr.isatty()


def _emit_fit(r, args):
    """The report, the boards the module runs on, and (--json) the result object last."""
    from trainer import board_fit
    from trainer.evaluate import _json_default, report_text
    import json
    import sys
    line, fits = board_fit.fits_text(args.out)
    r["boards"] = fits
    r["board"] = args.board
    print(report_text(r))
    print(("fitted for %s; " % args.board if args.board else "") + line)
    if args.json:
        print(json.dumps(r, sort_keys=True, default=_json_default))
    sys.stdout.flush()


def add_parser(subparsers):
    """Register `fit` on an argparse subparsers object (`eval`: `trainer.evaluate`)."""
    p = subparsers.add_parser("fit", help="train on recordings and write a weights module",
                              description="Train the device network on TRAIN recordings (files or "
                              "folders of .npz), evaluate on TEST, write the weights module.")
    p.add_argument("train", nargs="+", metavar="TRAIN", help="recording files or folders")
    p.add_argument("--test", nargs="+", metavar="TEST", help="recordings scored after the fit (every window)")
    p.add_argument("--out", required=True, metavar="FILE", help="weights module to write (e.g. my_weights.py)")
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    from boards import profiles
    p.add_argument("--board", choices=profiles.BOARDS, metavar="BOARD",
                   help="fit for this board (%s): its channel count and sample rate (recordings at "
                   "another rate are resampled, with a warning); refuses a fit it could not run "
                   "(default: the report says which boards the module runs on)" % ", ".join(profiles.BOARDS))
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
    p.add_argument("--select", type=_select_arg, metavar="F:H,...",
                   help="per-user choice of feature set and hidden width by the cross-validated "
                   "control cost on TRAIN, e.g. td3:10,td3:20,hudgins4:20 (overrides --features/--hidden; "
                   "ties go to the earlier one)")
    p.add_argument("--no-calibration", action="store_true",
                   help="write no control calibration (the device uses hand_config's defaults)")
    p.add_argument("--plot", metavar="FILE", help="write the confusion matrix as a PNG")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object (last line)")
    p.add_argument("--quiet", action="store_true", help="no progress bar (none when stderr is not a terminal)")
    p.set_defaults(func=_cmd_fit)
