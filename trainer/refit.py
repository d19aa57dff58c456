"""`trainer refit OLD_WEIGHTS RECORDING --out NEW`: adapt yesterday's weights
to a short new recording (one repetition of each gesture, about 30 s:
`trainer record --protocol refit`).

What changes between two donnings is mostly where the electrodes sit and how
well they touch the skin; the gestures stay. The re-fit keeps the old model's
features and feature parameters, classes, window and hop, and
  1. re-estimates the input normalisation (mean and spread of every
     transformed feature) on the new recording (`fit.normaliser`);
  2. warm-starts from the old network (dequantised, `dequantize`): the old
     network, frozen, is fed through an affine map of its inputs z -> A z + c
     fitted on the new windows with a penalty pulling A to the identity and c
     to 0 (`input_map`; folded into the first layer), so the old decision
     structure is moved onto the new sites rather than learnt again from 30 s;
  3. re-estimates the class statistics (class means and pooled covariance:
     an LDA through the same integer kernel, `lda.as_network`) on the new
     windows, and runs both side by side as one network whose logits are the
     sum of the two (`joined`: F-(H+K)-K, the device's kernel unchanged);
  4. refreshes every block fitted to the signal from the new recording only:
     the signal-quality limits (`trainer.quality.fit_limits`) and the control
     calibration (rest gate, confidence thresholds, VOTE_N/ONSET_K:
     `trainer.calibrate`, the search `trainer fit` runs).

One repetition has no repetition to hold out, so for the cross-validated steps
(quality margins, control calibration) every segment is cut at its middle into
two halves that act as two repetitions (`split_halves`: the second half starts
a new run, as after a sample-counter gap). A fresh fit on the same short
recording (`trainer fit` on `split_halves` of it) is the baseline the re-fit
must beat (`benchmarks/refit.py`).

Chosen on the 3DC TRAIN files only (the old weights fitted on a participant's
train file at channels 0,3,7 with `--model net --no-calibration`; the short
recording its cycle 1 with the armband turned one electrode either way; window
accuracy of the float layers on its cycles 2-4 at those sites, 12 participants
x 2 directions, mean; throwaway scripts, the protocol `benchmarks/refit.py
--tune` runs with the benchmark's own fits; the test files were not read):
a fresh LDA 0.759 (a fresh net 0.717); the old network renormalised only
0.563 (2 participants); fine-tuning all its weights from the old ones (L2
towards them, 0.03 / 0.3) 0.742 / 0.658; the input map (PENALTY 0.05 / 0.1 / 0.2 / 1.0: 0.766
/ 0.769 / 0.759 / 0.716; per-channel 3x3 blocks only 0.733); the map beside
the LDA (KIND "net+lda") 0.771, ahead of the fresh LDA for 14 of the 24;
amplitude copies (AUGMENT) helped the map (0.764 -> 0.769) but not the LDA
(0.759 -> 0.756), so only the map is fitted on them. Choosing the mix per user
by cross-validation on the two halves scored lower (0.768) than the fixed sum.
"""

import os
import sys
import time

import numpy as np

from device import config, hand_config
from device import model as dmodel
from host.recording import COUNTER_MOD, Recording
from trainer import calibrate as calib
from trainer import export, features, fit, lda, metrics, windows
from trainer import quality as tquality
from trainer.evaluate import (FitError, _FieldModule, _json_default, calibration_text, device_predict,
                              extract, load, log)

PENALTY = 0.1             # input map: loss += PENALTY * (|A - I|^2 + |c|^2)
ITERATIONS = 100          # L-BFGS iterations of the input map
# Amplitude gains added to the short recording's windows (log2 features shifted
# exactly as the gain shifts them, `features.gain_shift_q8`): one repetition
# shows one effort level, the next day's effort differs.
AUGMENT = (0.7, 1.4)
KINDS = ("net+lda", "net", "lda", "renorm")   # see `refit_layers`
KIND = "net+lda"          # the best mean on the TRAIN files (module docstring)
KIND_TEXT = {"net+lda": "the old network through a fitted input map beside the new class statistics' LDA",
             "net": "the old network through a fitted input map",
             "lda": "LDA discriminants of the new class statistics",
             "renorm": "the old network on the new normalisation"}
MIN_GESTURE_S = 2.0       # each class needs at least this much recording (s of windows)


class RefitError(FitError):
    """A user-facing problem with the inputs of `trainer refit`."""


# --- the old model ---
def load_old(path):
    """(module, device Model, QuantModel) of the weights module at `path`;
    RefitError naming the problem."""
    try:
        mod = export.load_weights_module(path)
        m = dmodel.load_model(mod)
        qm = export.from_module(mod)
    except (OSError, dmodel.WeightsError) as e:
        raise RefitError("OLD_WEIGHTS: %s" % e) from None
    except Exception as e:           # not a weights module: syntax error, missing names, ...
        raise RefitError("OLD_WEIGHTS: %s is not a valid weights module: %s: %s"
                         % (path, type(e).__name__, e)) from None
    return mod, m, qm


def dequantize(qm):
    """Float layers (W1 [H,F], b1 [H], W2 [K,H], b2 [K]) and the (mean, std)
    of the transformed features that `qm` (export.quantize's output) encodes:
    z = (u - mean) / std, logits = tanh(z W1' + b1) W2' + b2."""
    f = qm.fields
    if f["TRANSFORM"] != "log2":
        raise RefitError("OLD_WEIGHTS uses the %r input transform; refit handles log2 (refit it with "
                         "`trainer fit`)" % f["TRANSFORM"])
    one = float(config.Z_ONE)
    w1 = qm.w1 / float(1 << qm.f1)
    b1 = qm.b1 / (one * (1 << qm.f1))
    w2 = qm.w2 / float(1 << qm.f2)
    b2 = qm.b2 / (one * (1 << qm.f2))
    mean = qm.off.astype(np.float64)
    std = float(1 << 20) / qm.mul.astype(np.float64)
    return (w1, b1, w2, b2), mean, std


# --- the new recording ---
def split_halves(rec):
    """`rec` with every segment cut at its middle into two segments, the first
    half repetition 0 and the second repetition 1, the second starting a new
    run (a sample-counter jump at the cut): two groups to cross-validate on."""
    starts, lengths, reps = [], [], []
    jump = np.zeros(rec.n_samples, dtype=np.int64)
    for s, n in zip(rec.segment_starts.tolist(), rec.segment_lengths.tolist()):
        h = n // 2
        if h < 1:
            starts.append(s), lengths.append(n), reps.append(0)
            continue
        starts += [s, s + h]
        lengths += [h, n - h]
        reps += [0, 1]
        jump[s + h] = 1
    counter = (rec.sample_counter.astype(np.int64) + np.cumsum(jump)) % COUNTER_MOD
    return Recording(rec.emg, rec.fs, rec.labels, segment_starts=starts, segment_lengths=lengths,
                     segment_repetition=reps, channel_names=rec.channel_names,
                     class_names=rec.class_names, adc_bits=rec.adc_bits, adc_min=rec.adc_min,
                     adc_max=rec.adc_max, gain=rec.gain, subject=rec.subject, session=rec.session,
                     sample_counter=counter, path=rec.path, extra=rec.extra)


def check_recording(rec, m, min_gesture_s=MIN_GESTURE_S):
    """RefitError unless `rec` fits the old model `m`: same rate, ADC range and
    classes, the model's electrodes present, and `min_gesture_s` of windows of
    every class."""
    where = rec.path or "RECORDING"
    if int(round(rec.fs)) != m.fs:
        raise RefitError("%s is sampled at %g Hz but OLD_WEIGHTS were trained for %d Hz"
                         % (where, rec.fs, m.fs))
    if (rec.adc_min, rec.adc_max) != (m.adc_min, m.adc_max):
        raise RefitError("%s has ADC range %d..%d but OLD_WEIGHTS expect %d..%d"
                         % (where, rec.adc_min, rec.adc_max, m.adc_min, m.adc_max))
    if max(m.electrodes) >= rec.n_channels:
        raise RefitError("OLD_WEIGHTS read electrodes %s but %s has %d channels"
                         % (",".join(map(str, m.electrodes)), where, rec.n_channels))
    if tuple(rec.class_names) != tuple(m.class_names):
        raise RefitError("%s has classes %s but OLD_WEIGHTS predict %s"
                         % (where, ",".join(rec.class_names), ",".join(m.class_names)))
    win = windows.cut(rec, m.window, m.hop)
    need = int(np.ceil(min_gesture_s * rec.fs / m.hop))
    counts = np.bincount(win.labels, minlength=len(m.class_names)) if len(win) else \
        np.zeros(len(m.class_names), dtype=np.int64)
    short = ["%s %.1f s" % (c, counts[i] * m.hop / rec.fs) for i, c in enumerate(m.class_names)
             if counts[i] < need]
    if short:
        raise RefitError("%s is too short: every gesture needs %.1f s (one repetition of each; "
                         "`trainer record --protocol refit`), it has %s"
                         % (where, min_gesture_s, ", ".join(short)))


# --- the warm-started network and the new class statistics ---
def input_map(z, y, init, penalty=PENALTY, iterations=ITERATIONS):
    """The old network (`init` = W1, b1, W2, b2, frozen) fed through an affine
    map of its inputs, z -> A z + c, fitted on (z, y): cross-entropy + penalty
    * (|A - I|^2 + |c|^2), one L-BFGS run of at most `iterations` iterations
    (deterministic: float64, one thread). The map folds into the first layer:
    returns (W1 A, b1 + W1 c, W2, b2)."""
    import torch
    threads = torch.get_num_threads()
    det = torch.are_deterministic_algorithms_enabled()
    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True)
    try:
        w1, b1, w2, b2 = (torch.as_tensor(np.asarray(a_, dtype=np.float64)) for a_ in init)
        n = w1.shape[1]
        eye = torch.eye(n, dtype=torch.float64)
        d = torch.zeros((n, n), dtype=torch.float64, requires_grad=True)
        c = torch.zeros(n, dtype=torch.float64, requires_grad=True)
        x = torch.as_tensor(np.asarray(z, dtype=np.float64))
        t = torch.as_tensor(np.asarray(y, dtype=np.int64))
        ce = torch.nn.CrossEntropyLoss()
        opt = torch.optim.LBFGS([d, c], lr=1.0, max_iter=iterations, line_search_fn="strong_wolfe")

        def closure():
            opt.zero_grad()
            logits = torch.tanh((x @ (eye + d).T + c) @ w1.T + b1) @ w2.T + b2
            loss = ce(logits, t) + penalty * ((d ** 2).sum() + (c ** 2).sum())
            loss.backward()
            return loss

        opt.step(closure)
        a_m = (eye + d).detach().numpy()
        c_v = c.detach().numpy()
    finally:
        torch.set_num_threads(threads)
        torch.use_deterministic_algorithms(det)
    w1n, b1n, w2n, b2n = (np.asarray(v, dtype=np.float64) for v in init)
    return w1n @ a_m, b1n + w1n @ c_v, w2n, b2n


def joined(net, lda_layers):
    """One F-(H+K)-K network whose logits are the sum of the two networks'
    (hidden layers side by side): runs on the device's kernel unchanged."""
    w1a, b1a, w2a, b2a = net
    w1b, b1b, w2b, b2b = lda_layers
    return (np.vstack([w1a, w1b]), np.concatenate([b1a, b1b]), np.hstack([w2a, w2b]), b2a + b2b)


def augmented(u, y, n_channels, feature_set, gains=AUGMENT):
    """(u, y) with copies of every window at each amplitude gain in `gains`
    (log2 features: `features.gain_shift_q8`)."""
    if not gains:
        return u, y
    us = [u] + [np.maximum(0, u + features.gain_shift_q8(feature_set, n_channels, g)) for g in gains]
    return np.vstack(us), np.tile(y, len(us))


def refit_layers(old_qm, u, y, n_classes, kind=KIND, penalty=PENALTY, iterations=ITERATIONS,
                 gains=AUGMENT):
    """(layers, mean, std) adapted to transformed features u [W, F] with labels y:
    the normalisation re-estimated on u (`fit.normaliser`), then by `kind`:
      "net"      the old network through a fitted map of its inputs (`input_map`)
      "lda"      the new class statistics (class means, pooled covariance) as an
                 LDA through the same integer kernel (`lda.as_network`)
      "net+lda"  both, their logits summed (`joined`)
      "renorm"   the old network on the new normalisation alone
    The input map is fitted on the windows augmented at the gains in `gains`
    (on the TRAIN files it helped the map, 0.764 -> 0.769 mean, and not the LDA,
    0.759 -> 0.756)."""
    init, _, _ = dequantize(old_qm)
    mean, std = fit.normaliser(u)
    z = fit.normalise(u, mean, std)
    if kind not in KINDS:
        raise ValueError("kind must be one of %s, got %r" % (", ".join(KINDS), kind))
    if kind == "renorm":
        return init, mean, std
    parts = []
    if kind in ("net", "net+lda"):
        ua, ya = augmented(u, y, old_qm.fields["CHANNELS"], old_qm.fields["FEATURES"], gains)
        parts.append(input_map(fit.normalise(ua, mean, std), ya, init, penalty, iterations))
    if kind in ("lda", "net+lda"):
        parts.append(lda.as_network(lda.LDA().fit(z, y, n_classes), z))
    return (parts[0] if len(parts) == 1 else joined(*parts)), mean, std


# --- the command ---
def run_refit(old_weights, recording, out=None, kind=KIND, penalty=PENALTY, iterations=ITERATIONS,
              calibrate=True, test=()):
    """Re-fit the weights module `old_weights` to `recording` (a path); write
    `out` if given. Returns the result dict (the `--json` object)."""
    t0 = time.perf_counter()
    _, m, old_qm = load_old(old_weights)
    if out and not os.path.isdir(os.path.dirname(os.path.abspath(out))):
        raise RefitError("--out %s: folder %s does not exist" % (out, os.path.dirname(os.path.abspath(out))))
    recs = load([recording], "RECORDING")
    if len(recs) != 1:
        raise RefitError("RECORDING: give one recording file, got %d" % len(recs))
    rec = recs[0]
    check_recording(rec, m)
    log("  " + rec.describe())
    split = split_halves(rec)
    chs = list(m.electrodes)
    k = len(m.class_names)
    window, hop = m.window, m.hop
    fset, params, transform = m.features, tuple(m.feature_params), m.transform
    win = windows.cut(split, window, hop, fit.TRIM_MS, 0, fit.TRIM_END_MS)
    y = win.labels
    u = features.transform(extract([split], win, chs, window, fset, params, m.adc_min, m.adc_max),
                           transform)
    groups = win.repetition
    meta = dict(old_qm.meta)
    meta["gain"] = rec.gain if rec.gain else m.gain
    if m.gain and rec.gain and rec.gain != m.gain:
        log("warning: %s was recorded at front-end gain %g, OLD_WEIGHTS at %g; the new weights say %g"
            % (rec.path, rec.gain, m.gain, rec.gain))
    meta["quality"], quality_report = tquality.fit_limits([split], chs, window, hop, rec.fs,
                                                         m.adc_min, m.adc_max)

    def build(sel):
        layers, mu, sd = refit_layers(old_qm, u[sel], y[sel], k, kind, penalty, iterations)
        return layers, mu, sd, export.quantize(*layers, mu, sd, meta)

    t_fit = time.perf_counter()
    layers, mean, std, qm = build(np.ones(len(y), dtype=bool))
    fit_seconds = time.perf_counter() - t_fit
    calibration = None
    if calibrate and hand_config.REST_NAME in m.class_names:
        t_cal = time.perf_counter()
        rest_i = list(m.class_names).index(hand_config.REST_NAME)
        defaults = (hand_config.VOTE_N, hand_config.ONSET_K, hand_config.CONF_MIN_Q14)
        st = calib.oof_streams([split], chs, window, hop, fset, params, transform, "repetition",
                               lambda g: build(groups != g)[3], k, rest_i, rec.fs)
        calibration = calib.search(st, defaults)
        calibration["model"] = kind
        gate = calib.final_gate(st, calibration["gate_mult"])
        calibration["rest_gate_q4"] = list(gate)
        calibration["folds"] = "each segment's two halves in turn (2 folds)"
        calibration["seconds"] = time.perf_counter() - t_cal
        qm = export.with_control(qm, calibration["vote_n"], calibration["onset_k"],
                                 calibration["conf_q14"], gate)
        log("control calibration (%s): %s" % (calibration["folds"], calibration_text(calibration)))
    result = {"old_weights": os.fspath(old_weights), "recording": rec.path,
              "recording_s": rec.n_samples / rec.fs, "channels": chs, "class_names": list(m.class_names),
              "n_windows": int(len(y)), "model": kind, "penalty": penalty, "iterations": iterations,
              "calibration": calibration,
              "signal_quality": quality_report, "fit_seconds": fit_seconds}
    f_tr = extract([split], win, chs, window, fset, params, m.adc_min, m.adc_max)
    pred, _ = qm.predict(f_tr)
    pred_dev, _ = device_predict(_FieldModule(qm.fields), f_tr)     # the device's own kernel
    if np.any(pred_dev != pred):
        raise RuntimeError("integer emulation and device kernel disagree on %d of %d windows"
                           % (int(np.sum(pred_dev != pred)), len(pred)))
    result["recording_accuracy_device"] = float(np.mean(pred_dev == y))
    if test:
        te = load(test, "--test")
        for r in te:
            check_recording(r, m, 0.0)
        w_te = windows.cut_all(te, window, hop, 0.0)
        f_te = extract(te, w_te, chs, window, fset, params, m.adc_min, m.adc_max)
        sc = metrics.scores(w_te.labels, qm.predict(f_te)[0], list(m.class_names))
        result["test_accuracy_device"] = sc["accuracy"]
        result["test_balanced_accuracy_device"] = sc["balanced_accuracy"]
    if out:
        header = ("Re-fitted by `trainer refit` from %s on %s (%.1f s);\n"
                  "electrodes %s; %d Hz, window %d, hop %d samples; features %s, transform %s;\n"
                  "%d-%d-%d network: %s."
                  % (os.path.basename(os.fspath(old_weights)), rec.name, rec.n_samples / rec.fs,
                     ",".join(map(str, chs)), m.fs, window, hop, fset, transform, qm.n_in,
                     qm.n_hidden, qm.n_out,
                     KIND_TEXT[kind]))
        if calibration:
            header += ("\ncontrol calibrated on the new recording (%s): VOTE_N %d, ONSET_K %d,\n"
                       "CONF_MIN_Q14 %s, REST_GATE_Q4 %s."
                       % (calibration["folds"], calibration["vote_n"], calibration["onset_k"],
                          tuple(calibration["conf_q14"]), tuple(calibration["rest_gate_q4"])))
        export.write_weights_module(out, qm, header=header)
        dmodel.load_model(export.load_weights_module(out))    # the file reads back valid
        result["out"] = os.fspath(out)
    result["checksum"] = "0x%08x" % qm.fields["CHECKSUM"]
    result["refit_seconds"] = time.perf_counter() - t0
    return result


def report_text(r):
    """The human-readable report of `run_refit`'s result."""
    lines = ["re-fitted %s in %.1f s on %.1f s of recording (%s): %d windows, device accuracy on "
             "the recording %.1f%%" % (r["old_weights"], r["refit_seconds"], r["recording_s"],
                                      r["recording"], r["n_windows"], 100 * r["recording_accuracy_device"])]
    if r.get("test_accuracy_device") is not None:
        lines.append("on --test: accuracy %.1f%%, balanced %.1f%%"
                     % (100 * r["test_accuracy_device"], 100 * r["test_balanced_accuracy_device"]))
    if r.get("calibration"):
        lines.append("control: " + calibration_text(r["calibration"]))
    if r.get("out"):
        lines.append("wrote %s (checksum %s); the old module is unchanged" % (r["out"], r["checksum"]))
    return "\n".join(lines)


def _cmd_refit(args):
    import json
    r = run_refit(args.old_weights, args.recording, args.out, calibrate=not args.no_calibration,
                  test=args.test or ())
    print(report_text(r))
    if args.json:
        print(json.dumps(r, sort_keys=True, default=_json_default))
    sys.stdout.flush()
    return 0


def add_parser(subparsers):
    p = subparsers.add_parser("refit", help="adapt a weights module to a short new recording",
                              description="Adapt OLD_WEIGHTS to RECORDING (one repetition of each "
                              "gesture, `trainer record --protocol refit`): new input normalisation, "
                              "network warm-started from the old weights, signal-quality limits and "
                              "control calibration from the new recording.")
    p.add_argument("old_weights", metavar="OLD_WEIGHTS", help="weights module to adapt (.py)")
    p.add_argument("recording", metavar="RECORDING", help="the short new recording (.npz)")
    p.add_argument("--out", required=True, metavar="FILE", help="weights module to write (.py)")
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists (default: refuse)")
    p.add_argument("--test", nargs="+", metavar="TEST", help="recordings scored after the re-fit")
    p.add_argument("--no-calibration", action="store_true",
                   help="write no control calibration (the device uses hand_config's defaults)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object (last line)")
    p.set_defaults(func=_cmd_refit)


def check_args(a):
    """Argument checks before any work (`trainer.cli.CHECKS["refit"]`)."""
    from host import checks
    checks.weights_file(a.old_weights, "OLD_WEIGHTS")
    checks.data_paths([a.recording], "RECORDING")
    if os.path.isdir(a.recording):
        raise checks.UsageError("RECORDING %s is a folder; give the one recording file" % a.recording)
    checks.out_file(a.out, "--out", exts=(".py",), force=a.force)
    if os.path.abspath(a.out) == os.path.abspath(a.old_weights):
        raise checks.UsageError("--out %s is OLD_WEIGHTS: write the re-fit elsewhere (the old one "
                                "stays for rollback)" % a.out)
    checks.data_paths(a.test, "--test")


if __name__ == "__main__":      # pragma: no cover
    sys.exit("run it as `trainer refit`")
