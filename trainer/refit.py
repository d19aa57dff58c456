"""`trainer refit OLD_WEIGHTS RECORDING --out NEW`: adapt yesterday's weights
to a short new recording (one repetition of each gesture, about 30 s:
`trainer record --protocol refit`).

What changes between two donnings is mostly where the electrodes sit and how
well they touch the skin; the gestures stay. The re-fit keeps the old model's
features and feature parameters, classes, window and hop, and (the network
in `trainer.refit_model`, the rest with the steps of `trainer fit`)
  1. re-estimates the input normalisation (mean and spread of every
     transformed feature) on the new recording (`fit_data.normaliser`);
  2. fits the network to labels that follow the user's muscles: the
     movement windows before the user's EMG onset (the first window risen 10 %
     of the way from the rest level to the held level, `trainer.online`'s
     rule) hold rest EMG and are fitted as rest (`model_labels`; the
     calibration, quality and plausibility steps keep the prompt's labels);
  3. warm-starts from the old network (dequantised, `dequantize`): the old
     network, frozen, is fed through an affine map of its inputs z -> A z + c
     fitted on the new windows with a penalty pulling A to the identity and c
     to 0 (`input_map`; folded into the first layer), so the old decision
     structure is moved onto the new sites rather than learnt again from 30 s;
  4. re-estimates the class statistics (class means and pooled covariance:
     an LDA through the same integer kernel, `lda.as_network`) on the new
     windows, and runs both side by side as one network whose logits are the
     sum of the two (`joined`: F-(H+K)-K, the device's kernel unchanged);
  5. refreshes every block `trainer fit` fits to the signal, from the new
     recording only (`trainer.fit_blocks`; yesterday's are not kept: the
     electrodes moved): the signal-quality limits, the control calibration
     (rest gate, confidence thresholds, VOTE_N/ONSET_K, onset evidence: the
     search `trainer fit` runs, written as it priced it; the proportional
     speed levels) and the plausibility limits and confidence floors of the
     new network.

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

The pre-onset labels (step 2), the same protocol with the test files unread
(throwaway script, the benchmark's short recordings and old weights, float
layers quantised, no calibration; window accuracy pooled over 12 x 2):
prompt labels 0.770, pre-onset windows dropped 0.783, called rest 0.790
(2 % of the windows; the onset mark at 5 / 10 / 20 / 30 % of the rise: 0.788
/ 0.790 / 0.795 / 0.794, the 10 % of `trainer.online` kept). A fixed 250 /
500 / 1000 ms dropped at every run's start instead: 0.781 / 0.787 / 0.783.
On top of it none helped beyond +-0.002: per-electrode gain copies 0.788,
LDA shrinkage 0.1 0.789, PENALTY 0.05 / 0.2 0.791 / 0.790, windows at a 16-
sample hop (before the labels: 0.770 either way), the map fitted together
with the output layer or all weights (L2 towards the old ones; before the
labels: 0.768-0.772). The ceiling of these sites: an LDA of three whole
cycles at the turned sites scores 0.830 / 0.873 (+1 / -1) on the fourth
(0.915 unturned), so 30 s cannot be expected to reach 0.95 x the trained
position's accuracy there.
"""

import os
import sys
import time

import numpy as np

from device import model as dmodel
from host.recording import COUNTER_MOD, Recording
from trainer import export, fit, fit_blocks, fit_data, fit_score, metrics, windows
from trainer.evaluate import _json_default, calibration_text, load, log
from trainer.refit_model import (AUGMENT, ITERATIONS, KIND, KINDS, PENALTY, RefitError,  # noqa: F401
                                 augmented, dequantize, input_map, joined, refit_layers)

KIND_TEXT = {"net+lda": "the old network through a fitted input map beside the new class statistics' LDA",
             "net": "the old network through a fitted input map",
             "lda": "LDA discriminants of the new class statistics",
             "renorm": "the old network on the new normalisation"}
MIN_GESTURE_S = 2.0       # each class needs at least this much recording (s of windows)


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


# --- the command ---
def run_refit(old_weights, recording, out=None, kind=KIND, penalty=PENALTY, iterations=ITERATIONS,
              calibrate=True, test=()):
    """Re-fit the weights module `old_weights` to `recording` (a path); write
    `out` if given. Returns the result dict (the `--json` object)."""
    t0 = time.perf_counter()
    _, m, old_qm = load_old(old_weights)
    fit_score.check_out(out, RefitError)
    rec = load_one(recording, m)
    ts = training_set(split_halves(rec), m)
    meta = dict(old_qm.meta, gain=new_gain(rec, m))
    meta["quality"], quality_report = fit_blocks.quality_limits(ts)
    y_fit = model_labels(ts)

    def build(sel):
        layers, mu, sd = refit_layers(old_qm, ts.u[sel], y_fit[sel], len(m.class_names), kind, penalty,
                                      iterations)
        return export.quantize(*layers, mu, sd, meta)

    t_fit = time.perf_counter()
    qm = build(np.ones(len(ts.y), dtype=bool))
    fit_seconds = time.perf_counter() - t_fit
    calibration = None
    if calibrate and fit_blocks.can_calibrate(ts):
        t_cal = time.perf_counter()
        calibration, st = fit_blocks.search_control(ts, lambda g: build(ts.groups != g))
        calibration = fit_blocks.finish_control(calibration, st, kind, FOLDS, t_cal)
        log("control calibration (%s): %s" % (calibration["folds"], calibration_text(calibration)))
    qm, plausible_report = fit_blocks.with_plausible(ts, fit_blocks.with_fit_control(qm, calibration))
    result = {"old_weights": os.fspath(old_weights), "recording": rec.path,
              "recording_s": rec.n_samples / rec.fs, "channels": ts.chs, "class_names": ts.class_names,
              "n_windows": int(len(ts.y)), "pre_onset_windows": int(np.sum(y_fit != ts.y)),
              "model": kind, "penalty": penalty, "iterations": iterations,
              "calibration": calibration, "signal_quality": quality_report,
              "plausibility": plausible_report, "fit_seconds": fit_seconds}
    f_tr = ts.features(ts.recs, ts.win)
    pred_dev = fit_score.check_device(fit_score.unsaved(qm), f_tr, qm.predict(f_tr)[0])
    result["recording_accuracy_device"] = float(np.mean(pred_dev == ts.y))
    if test:
        result.update(test_figures(test, ts, m, qm))
    if out:
        fit_score.write_module(out, qm, refit_header(old_weights, rec, ts, qm, kind, calibration))
        result["out"] = os.fspath(out)
    result["checksum"] = "0x%08x" % qm.fields["CHECKSUM"]
    result["refit_seconds"] = time.perf_counter() - t0
    return result


FOLDS = "each segment's two halves in turn (2 folds)"   # the calibration's folds (`split_halves`)


def load_one(recording, m):
    """The one recording at path `recording`, checked against the old model `m`."""
    recs = load([recording], "RECORDING")
    if len(recs) != 1:
        raise RefitError("RECORDING: give one recording file, got %d" % len(recs))
    check_recording(recs[0], m)
    log("  " + recs[0].describe())
    return recs[0]


def new_gain(rec, m):
    """The front-end gain the new weights say (V/V): the recording's, else the old model's."""
    if m.gain and rec.gain and rec.gain != m.gain:
        log("warning: %s was recorded at front-end gain %g, OLD_WEIGHTS at %g; the new weights say %g"
            % (rec.path, rec.gain, m.gain, rec.gain))
    return rec.gain if rec.gain else m.gain


def training_set(split, m):
    """The `fit_data.TrainSet` of the halved recording `split` for the old model
    `m`: its electrodes, features, window and hop; groups = the two halves."""
    win = fit_data.cut_windows([split], m.window, m.hop, fit.TRIM_MS, fit.TRIM_END_MS)
    return fit_data.TrainSet([split], split, m.window, m.hop, fit.TRIM_MS, fit.TRIM_END_MS, m.features,
                             m.transform, win, list(m.electrodes), tuple(m.feature_params),
                             groups=win.repetition, group_kind="repetition").with_u()


def model_labels(ts):
    """The labels the network is fitted to: `ts.y` with the movement windows
    before the user's EMG onset called rest (`fit_data.with_onset_labels`, as
    `trainer fit` does); `ts.y` itself where the recording has no rest class."""
    return fit_data.with_onset_labels(ts).fit_y


def test_figures(test, ts, m, qm):
    """Accuracy and balanced accuracy of `qm` on every window of the --test recordings."""
    te = load(test, "--test")
    for r in te:
        check_recording(r, m, 0.0)
    w_te = windows.cut_all(te, ts.window, ts.hop, 0.0)
    sc = metrics.scores(w_te.labels, qm.predict(ts.features(te, w_te))[0], ts.class_names)
    return {"test_accuracy_device": sc["accuracy"], "test_balanced_accuracy_device": sc["balanced_accuracy"]}


def refit_header(old_weights, rec, ts, qm, kind, calibration):
    """The re-fitted weights module's header."""
    text = ("Re-fitted by `trainer refit` from %s on %s (%.1f s);\n"
            "electrodes %s; %d Hz, window %d, hop %d samples; features %s, transform %s;\n"
            "%d-%d-%d network: %s."
            % (os.path.basename(os.fspath(old_weights)), rec.name, rec.n_samples / rec.fs,
               ",".join(map(str, ts.chs)), int(round(rec.fs)), ts.window, ts.hop, ts.feature_set,
               ts.transform, qm.n_in, qm.n_hidden, qm.n_out, KIND_TEXT[kind]))
    return text + (fit_score.control_header(calibration, "the new recording") if calibration else "")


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
    if r.get("plausibility"):
        p = r["plausibility"]
        lines.append("plausibility limits from the new recording (%d windows): confidence floors %s Q14"
                     % (p["windows"], tuple(p["plaus_conf_floor_q14"])))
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
                              "network warm-started from the old weights; signal-quality limits, "
                              "control calibration and plausibility limits from the new recording only.")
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
