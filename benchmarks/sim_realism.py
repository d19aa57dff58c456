"""Realism report: the 3DC participants and the simulated subjects, side by side,
through the same pipeline and protocol.

    python benchmarks/sim_realism.py [--json] [--data ../shared/datasets/3dc]
        [--participants 1-12] [--subjects 2,3,...] [--sessions 9] [--jobs 2]
        [--skip-real] [--changes]

Protocol (both): 4 cycles of the 5 gestures, each held 5 s from a prompt, in
the 3DC order (rest, class 3, class 4, grasp, open; each starts from rest,
the rest between them not recorded), then after a break 4 more cycles with
the electrodes still on; train on the
first 4 (`trainer fit`, td3, 9-10-5 net, 128-sample windows, hop 64), test
on the other 4. 3DC: pNN_train -> pNN_test, channels 0,3,7, 1000 Hz. Sim:
the calibrated subjects at the same 1000 Hz (so windows last the same
128 ms), the second block 5 minutes later (`Changes(drift_hours=5/60)`,
the same donning). Each sim subject runs SESSIONS such sessions (new
seeds each, SESSION_SEED_STEP apart) and its figure per measure is their
median; a 3DC participant has one session, its figure is that session's.
The table's last column is the range of the sim sessions on their own.

Measures (per subject; `emg_stats.py` for the signal ones):
  raw_accuracy         device integer net, every test window inside a segment
  error_first_0_5s     error rate of stream windows ending < 0.5 s after a change
  error_later          ... and of the later windows
  rest_false_onsets_per_min  movement onsets in rest (after its first 0.5 s)
                       through device.hand.control.Smoother with the hand_config defaults
  rms_ratio_<class>    steady window RMS / rest RMS, mean over the 3 channels
                       (wrist_a = 3DC wrist_flexion / sim class 3, wrist_b = class 4)
  onset_ramp_ms        time until the channel pattern reaches its steady spread
  median_frequency_hz  of steady active windows
  rest_rep_level_log_sd, rest_rep_jitter_log_sd  rest level between rest
                       elicitations (all channels, and per channel around it)
  rest_first_log_dev   the first rest of a block against the block's others
  pre_log_dev          the first 100 ms of elicitations not yet moving, against rest
  hold_drift_level_log_mean, _sd, hold_drift_pattern_log  late minus early part of a hold
  raw_accuracy_reverse the same net trained on the second block, scored on the first
  accuracy_block_swap  |raw_accuracy - raw_accuracy_reverse|: how much a subject's
                       accuracy moves between blocks (its session-to-session noise)
A sim median is "within tolerance" when it is within TOL_REL (25 %) of the 3DC
median; accuracy (both ways, and their difference) and error rates within TOL_ABS (3, 6 and
3 points), false
onsets within one onset in the median participant's counted rest (the
measure's resolution, ~3.3/min; 1.5/min without 3DC); the pooled rates
(onsets / counted minutes over all subjects, Poisson 95 % interval) are
printed below the table. With --json the last line is
{"real": {...}, "sim": {...}} (same keys, each a list over subjects).
With --changes: the everyday changes applied to the sim test block
(accuracy and false onsets of nets trained without them).
"""

import json
import os
import statistics
import sys
import tempfile
from array import array

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "benchmarks"))

import numpy as np  # noqa: E402

import emg_stats as st  # noqa: E402
from device import hand_config as hc  # noqa: E402
from hal_sim.subjects import DEFAULT_SUBJECTS  # noqa: E402
from host.checks import EXIT_USAGE, Parser, UsageError, at_least, int_span  # noqa: E402
from host.pyfile import import_file  # noqa: E402

DEFAULT_DATA = os.path.join(ROOT, "..", "shared", "datasets", "3dc")
CHANNELS_3DC = "0,3,7"
FS_SIM = 1000
HOLD_S = 5.0
GAP_S = 1.5                                  # unrecorded rest before each elicitation
CYCLES = 4
ORDER = ("rest", 3, 4, "grasp", "open")     # 3DC's stored order (labels 0, 3, 4, 2, 1)
BREAK_HOURS = 5.0 / 60.0
SEED_BASE = 3000                             # seeds of a sim subject's session in the everyday-change table
REPORT_SEED_BASE = 1003000                   # seeds of a sim subject's first report session (train, test)
SESSION_SEED_STEP = 100000                   # ... and of its next sessions
SESSIONS = 9                                 # sessions per sim subject (odd); its figure is their median
# Session 6 chose 9 sessions (was 3) from the screening's session noise: a subject's single sessions
# spread by 2.2-4.4 x less than the 3DC range on 8 measures, so 3 left one range end out at random.
# The report's sessions moved from 3000+ to 1003000+ so the 9 are fresh: the 3-session report and
# an experiment with 6 more (3000+ ... 803000+) had been seen.
EARLY_S = 0.5
TOL_REL = 0.25                               # medians within 25 % of the 3DC median, except:
TOL_ABS = {"raw_accuracy": 0.03, "raw_accuracy_reverse": 0.03, "accuracy_block_swap": 0.03,
           "error_first_0_5s": 0.06, "error_later": 0.03,
           "rest_false_onsets_per_min": 1.5}  # absolute tolerances (fractions, per minute; the accuracies
                                              # and their block-to-block difference in the same 3 points)
KEYS = ("raw_accuracy", "error_first_0_5s", "error_later", "rest_false_onsets_per_min",
        "rms_ratio_open", "rms_ratio_grasp", "rms_ratio_wrist_a", "rms_ratio_wrist_b",
        "onset_ramp_ms", "median_frequency_hz", "rest_rep_level_log_sd", "rest_rep_jitter_log_sd",
        "rest_first_log_dev", "pre_log_dev", "hold_drift_level_log_mean", "hold_drift_level_log_sd",
        "hold_drift_pattern_log", "raw_accuracy_reverse", "accuracy_block_swap")
STATS_KEYS = KEYS[10:17]                     # from emg_stats
FLOOR_ZERO = ("accuracy_block_swap",)        # range checked from 0 (an absolute difference)
CHANGE_SET = (("none", {}), ("shift 5 mm", {"shift_mm": 5.0}), ("drift 1 h", {"drift_hours": 1.0}),
              ("fatigue 0.6", {"fatigue": 0.6}), ("arm front", {"arm": "front"}), ("arm up", {"arm": "up"}),
              ("day 2", {"day": 2}))


def stream(model, emg, labels):
    """(window end sample, true label at it, raw class, confidence Q14) of the
    device classifier over the continuous stream."""
    from device.dsp.pipeline import Classifier
    clf = Classifier(model)
    ring = clf.ring
    x = np.clip(emg[:, list(model.electrodes)].astype(np.int64), model.adc_min, model.adc_max)
    frame = array("i", [0] * model.channels)
    out = []
    rows = x.tolist()
    for t, row in enumerate(rows):
        for c in range(model.channels):
            frame[c] = row[c]
        ring.push_frame(frame)
        k = clf.step()
        if k >= 0:
            out.append((t, int(labels[t]), k, clf.confidence))
    return out


def stream_measures(s, seg_starts, fs, hop_s, rest=0):
    """Early/late error and rest false onsets of one test stream."""
    from device.hand.control import Smoother
    t = np.array([w[0] for w in s])
    y = np.array([w[1] for w in s])
    k = np.array([w[2] for w in s])
    since = (t - seg_starts[np.searchsorted(seg_starts, t, side="right") - 1]) / fs
    early = since < EARLY_S
    err = k != y
    sm = Smoother(int(max(y.max(), k.max())) + 1, rest, hc.VOTE_N, hc.ONSET_K, hc.CONF_MIN_Q14)
    dec = np.array([sm.step(int(c), int(q)) for _, _, c, q in s])
    prev = np.concatenate(([rest], dec[:-1]))
    counted = (y == rest) & ~early
    onsets = counted & (dec != rest) & (dec != prev)
    minutes = counted.sum() * hop_s / 60.0
    return {"error_first_0_5s": float(err[early].mean()), "error_later": float(err[~early].mean()),
            "rest_false_onsets_per_min": float(onsets.sum() / minutes) if minutes else float("nan"),
            "_rest_onsets": int(onsets.sum()), "_rest_minutes": float(minutes)}


def evaluate(train, test, channels, tmp, tag, fit_kw=None, reverse=True):
    """All measures of one subject: train/test are recording paths. With
    `reverse`, also the net trained on the test block and scored on the
    training block (how much a subject's accuracy depends on which block is
    the test)."""
    from device.model import load_model
    from trainer import fit
    from trainer.recording import load_recording
    out = os.path.join(tmp, "w_%s.py" % tag)
    r = fit.run_fit([train], [test], out=out, channels=channels, **(fit_kw or {}))
    model = load_model(import_file(out))
    te = load_recording(test)
    s = stream(model, te.emg, te.labels)
    res = {"raw_accuracy": float(r["test_accuracy_device"])}
    res.update(stream_measures(s, np.asarray(te.segment_starts), te.fs, model.hop / te.fs))
    res["_model"] = out
    if reverse:
        rv = fit.run_fit([test], [train], out=os.path.join(tmp, "w_%s_rev.py" % tag), channels=channels,
                         **(fit_kw or {}))
        res["raw_accuracy_reverse"] = float(rv["test_accuracy_device"])
        res["accuracy_block_swap"] = abs(res["raw_accuracy"] - res["raw_accuracy_reverse"])
    return res


def signal_measures(recs, chans):
    """rms ratios, onset ramp and median frequency over both blocks."""
    xs, segs, off = [], [], 0
    for b, rec in enumerate(recs):
        x = rec.emg[:, chans].astype(float)
        for s, n, rep in zip(rec.segment_starts, rec.segment_lengths, rec.segment_repetition):
            segs.append(st.Seg(int(s) + off, int(n), int(rec.labels[s]), int(rep), b))
        xs.append(x)
        off += len(x)
    d = st.subject_stats(np.concatenate(xs), recs[0].fs, segs)
    names = ("open", "grasp", "wrist_a", "wrist_b")
    res = {"rms_ratio_" + n: float(v) for n, v in zip(names, d["rms_ratio"])}
    res["onset_ramp_ms"] = d["ramp_ms"]
    res["median_frequency_hz"] = d["mdf_hz"]
    for k in STATS_KEYS:
        res[k] = d[k]
    res["_stats"] = d
    return res


def real_subject(data, pid, tmp):
    from trainer.recording import load_recording
    tr, te = (os.path.join(data, "p%02d_%s.npz" % (pid, b)) for b in ("train", "test"))
    res = evaluate(tr, te, CHANNELS_3DC, tmp, "p%02d" % pid)
    chans = [int(c) for c in CHANNELS_3DC.split(",")]
    res.update(signal_measures([load_recording(tr), load_recording(te)], chans))
    return res


def protocol_steps(class_names):
    """Steps and repetitions: before every recorded 5-s elicitation an
    unrecorded GAP_S of rest (3DC files start from rest: the level is at rest
    for the first ~0.3 s of every elicitation, see measure_3dc)."""
    steps, reps = [], []
    for r in range(CYCLES):
        for g in ORDER:
            steps += [("rest", GAP_S), (class_names[g] if isinstance(g, int) else g, HOLD_S)]
            reps += [r, r]
    return steps, reps


def keep_segments(rec, keep):
    """The recording with only the segments where `keep` is true, concatenated
    (as the 3DC files are)."""
    from trainer.recording import Recording
    idx = np.flatnonzero(keep)
    parts = [np.arange(rec.segment_starts[i], rec.segment_starts[i] + rec.segment_lengths[i]) for i in idx]
    sel = np.concatenate(parts)
    lengths = np.array([len(p) for p in parts])
    return Recording(rec.emg[sel], rec.fs, rec.labels[sel],
                     segment_starts=np.concatenate(([0], np.cumsum(lengths)[:-1])), segment_lengths=lengths,
                     segment_repetition=np.asarray(rec.segment_repetition)[idx],
                     channel_names=rec.channel_names, class_names=rec.class_names, adc_bits=rec.adc_bits,
                     adc_min=rec.adc_min, adc_max=rec.adc_max, gain=rec.gain, subject=rec.subject,
                     session=rec.session)


def sim_recordings(subject, tmp, test_changes=None, seed_base=SEED_BASE):
    """(train path, test path) of the realism protocol for sim `subject`."""
    from device import config
    from hal_sim.changes import Changes
    from hal_sim.recordings import simulate_recording
    from trainer.recording import save_recording
    steps = protocol_steps(config.CLASS_NAMES)
    s_tr, s_te = seed_base + 2 * subject, seed_base + 2 * subject + 1
    kw = dict(test_changes or {})
    kw["drift_hours"] = BREAK_HOURS + kw.get("drift_hours", 0.0)     # the 5-minute break, plus any drift
    ch = Changes(**kw)
    tr = simulate_recording(s_tr, subject=subject, fs=FS_SIM, steps=steps, session="block1")
    te = simulate_recording(s_te, subject=subject, fs=FS_SIM, steps=steps, session="block2",
                            changes=ch, donning=s_tr if ch.day == 1 else None)
    paths = []
    keep = np.arange(len(steps[0])) % 2 == 1
    for name, rec in (("train", keep_segments(tr, keep)), ("test", keep_segments(te, keep))):
        p = os.path.join(tmp, "sim%d_%d_%s_%s.npz" % (subject, seed_base, name, abs(hash(ch.describe()))))
        save_recording(p, rec)
        paths.append(p)
    return paths


def session_base(k):
    """Seed base of a sim subject's k-th session (k = 0, 1, ...)."""
    return REPORT_SEED_BASE + SESSION_SEED_STEP * k


def sim_subject(subject, tmp, seed_base=SEED_BASE):
    """All measures of one session of sim `subject` (its seeds from `seed_base`)."""
    from trainer.recording import load_recording
    tr, te = sim_recordings(subject, tmp, seed_base=seed_base)
    res = evaluate(tr, te, "all", tmp, "sim%d_%d" % (subject, seed_base))
    res.update(signal_measures([load_recording(tr), load_recording(te)], [0, 1, 2]))
    return res


def subject_median(sessions):
    """A sim subject's figure per key: the median over its sessions (None
    where no session could measure it). With an odd number of sessions the
    median of a subject's figures is above or below its population median
    equally often, so the population's median stays the one-session median
    (a mean would not: |forward - reverse| is skewed)."""
    out = {}
    for k in KEYS:
        v = [float(r[k]) for r in sessions if np.isfinite(float(r[k]))]
        out[k] = float(np.median(v)) if v else float("nan")
    out["_rest_onsets"] = sum(r["_rest_onsets"] for r in sessions)
    out["_rest_minutes"] = sum(r["_rest_minutes"] for r in sessions)
    return out


def _job(job):
    """One unit of the report, for a worker process: ('real', pid, data, tmp)
    or ('sim', subject, seed base, data, tmp) -> (job without data and tmp,
    measures: no private keys but the rest exposure)."""
    import contextlib
    import io
    try:
        import torch
        torch.set_num_threads(1)
    except ImportError:
        pass
    kind, data, tmp = job[0], job[-2], job[-1]
    with contextlib.redirect_stderr(io.StringIO()):
        r = real_subject(data, job[1], tmp) if kind == "real" else sim_subject(job[1], tmp, job[2])
    return job[:-2], {k: v for k, v in r.items() if not k.startswith("_") or k in ("_rest_onsets", "_rest_minutes")}


def within(key, real, sim, tol_abs=TOL_ABS):
    lo, hi = min(real), max(real)
    if key in FLOOR_ZERO:                # a distance: 0 is its floor, not an end a subject can fall below
        lo = 0.0
    inside = all(lo - 1e-9 <= v <= hi + 1e-9 for v in sim)
    rm, sm = statistics.median(real), statistics.median(sim)
    tol = tol_abs[key] if key in tol_abs else TOL_REL * abs(rm)
    return inside, abs(sm - rm) <= tol, tol


def onset_tolerance(real_minutes):
    """Tolerance of the rest false-onset median, /min: one onset in the median
    3DC participant's counted rest (the measure's resolution: a participant
    has 4 rest segments, ~0.3 min counted), or TOL_ABS's without 3DC."""
    if not real_minutes:
        return TOL_ABS["rest_false_onsets_per_min"]
    return 1.0 / statistics.median(real_minutes)


def pooled_onsets(counts):
    """'N onsets in M min = R/min (95 % CI lo-hi)' over subjects' (onsets, minutes)."""
    from trainer.online import poisson_ci
    n = sum(c for c, _ in counts)
    m = sum(t for _, t in counts)
    lo, hi = poisson_ci(n)
    return "%d onsets in %.2f min = %.2f/min (95 %% CI %.2f-%.2f)" % (n, m, n / m, lo / m, hi / m)


def report(real, sim, tol_abs=TOL_ABS, one=None):
    """The table: per key the 3DC range and median, the sim subjects' (each
    the median of its sessions), the verdict, and (`one`) the range of the sim
    sessions on their own."""
    def fmt(v):
        return ("%.1f" % v) if abs(v) >= 10 else ("%.3f" % v)

    def col(v):
        return ("%s .. %s" % (fmt(min(v)), fmt(max(v))) if v else "-", fmt(statistics.median(v)) if v else "-")

    lines = ["%-27s %-16s %-7s | %-16s %-7s %-22s | %s" % ("measure", "3DC range", "median", "sim range", "median",
                                                          "in range / median (tol)", "sim one session")]
    ok_all = True
    for k in KEYS:
        r = [v for v in real.get(k) or () if v is not None]
        s = [v for v in sim.get(k) or () if v is not None]
        o = [v for v in (one or {}).get(k) or () if v is not None]
        if r and s:
            inside, med_ok, tol = within(k, r, s, tol_abs)
            ok_all &= inside and med_ok
            verdict = "%s / %s (%s)" % ("yes" if inside else "NO", "yes" if med_ok else "NO", fmt(tol))
        else:
            verdict = ""
        rr, rm = col(r)
        sr, sm = col(s)
        lines.append("%-27s %-16s %-7s | %-16s %-7s %-22s | %s" % (k, rr, rm, sr, sm, verdict, col(o)[0] if o else "-"))
    return "\n".join(lines), ok_all


def changes_table(subjects, tmp):
    """Accuracy and false onsets of day-1 nets on test blocks with each change."""
    rows = []
    for name, kw in CHANGE_SET:
        acc, fo = [], []
        for subj in subjects:
            tr, te = sim_recordings(subj, tmp, test_changes=kw)
            r = evaluate(tr, te, "all", tmp, "chg%d" % subj, reverse=False)
            acc.append(r["raw_accuracy"])
            fo.append(r["rest_false_onsets_per_min"])
        rows.append({"change": name, "options": kw, "raw_accuracy": acc, "rest_false_onsets_per_min": fo})
        print("%-12s raw accuracy median %.1f %% (%.1f-%.1f), rest false onsets median %.1f/min (max %.1f)"
              % (name, 100 * statistics.median(acc), 100 * min(acc), 100 * max(acc), statistics.median(fo),
                 max(fo)), file=sys.stdout, flush=True)
    return rows


def main(argv=None):
    ap = Parser(prog="benchmarks/sim_realism.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=DEFAULT_DATA, help="3DC folder (default %(default)s)")
    ap.add_argument("--participants", default="1-12", help="3DC participants (default %(default)s)")
    ap.add_argument("--subjects", default=",".join(map(str, DEFAULT_SUBJECTS)),
                    help="sim subjects (default: the population, %(default)s)")
    ap.add_argument("--skip-real", action="store_true", help="simulated subjects only")
    ap.add_argument("--changes", action="store_true", help="also the everyday-change table (sim)")
    ap.add_argument("--change-subjects", default=",".join(map(str, DEFAULT_SUBJECTS[:4])),
                    help="sim subjects for --changes (default: the population's first four, %(default)s)")
    ap.add_argument("--sessions", type=int, default=SESSIONS,
                    help="sessions per sim subject, its figure their median (default %(default)s)")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                    help="worker processes (default %(default)s)")
    ap.add_argument("--json", action="store_true", help="last line: {\"real\": {...}, \"sim\": {...}}")
    try:
        a = ap.parse_args(argv)
        pids = int_span(a.participants, 1, 99, "--participants")
        subs = int_span(a.subjects, 0, 10 ** 6, "--subjects")
        csubs = int_span(a.change_subjects, 0, 10 ** 6, "--change-subjects")
        at_least(a.sessions, 1, "--sessions")
        at_least(a.jobs, 1, "--jobs")
    except (UsageError, ValueError) as e:
        print("benchmarks/sim_realism.py: error: %s" % e, file=sys.stderr)
        return EXIT_USAGE
    try:
        import torch
        torch.set_num_threads(1)
    except ImportError:
        pass
    os.environ.setdefault("PYTHONHASHSEED", "0")
    real = {k: [] for k in KEYS}
    sim = {k: [] for k in KEYS}
    one = {k: [] for k in KEYS}                 # sim, every session on its own
    exposure = {"real": [], "sim": []}          # (rest onsets, counted rest minutes) per subject
    have_real = not a.skip_real and all(
        os.path.isfile(os.path.join(a.data, "p%02d_train.npz" % p)) for p in pids)
    if not a.skip_real and not have_real:
        print("sim_realism: no 3DC data at %s; simulated subjects only" % a.data, file=sys.stderr)
    import contextlib
    import io
    from concurrent.futures import ProcessPoolExecutor

    def put(acc, r):
        for k in KEYS:
            v = float(r[k])
            acc[k].append(round(v, 4) if np.isfinite(v) else None)   # None: not measurable (JSON null)

    def line(who, r):
        print(who + ": " + "  ".join("%s %.3g" % (k, r[k]) for k in KEYS), file=sys.stderr, flush=True)

    with tempfile.TemporaryDirectory() as tmp:
        jobs = [("real", p, a.data, tmp) for p in (pids if have_real else [])]
        jobs += [("sim", s, session_base(k), a.data, tmp) for s in subs for k in range(a.sessions)]
        with ProcessPoolExecutor(a.jobs) as ex:
            done = list(ex.map(_job, jobs))
        per_sim = {}
        for job, r in done:
            if job[0] == "real":
                put(real, r)
                exposure["real"].append((r["_rest_onsets"], r["_rest_minutes"]))
                line("3DC p%02d" % job[1], r)
            else:
                put(one, r)
                per_sim.setdefault(job[1], []).append(r)
                line("sim %d seeds %d+" % (job[1], job[2]), r)
        for subj in subs:
            r = subject_median(per_sim[subj])
            put(sim, r)
            exposure["sim"].append((r["_rest_onsets"], r["_rest_minutes"]))
            line("sim %d, median of %d sessions" % (subj, a.sessions), r)
        tol = dict(TOL_ABS, rest_false_onsets_per_min=onset_tolerance([m for _, m in exposure["real"]]))
        text, ok = report(real if have_real else {}, sim, tol, one)
        print("3DC participants %s vs simulated subjects %s (%d Hz, window 128, hop 64, channels %s / all)"
              % (a.participants if have_real else "-", a.subjects, FS_SIM, CHANNELS_3DC))
        print(text)
        for side in ("real", "sim"):
            if exposure[side]:
                print("rest false onsets pooled, %s: %s" % ("3DC" if side == "real" else "sim", pooled_onsets(exposure[side])))
        if have_real:
            print("every sim measure inside the 3DC range and every median within tolerance: %s"
                  % ("yes" if ok else "NO"))
        if a.changes:
            print("everyday changes on the sim test block of subjects %s (nets trained without them):"
                  % a.change_subjects)
            with contextlib.redirect_stderr(io.StringIO()):
                changes_table(csubs, tmp)
    if a.json:
        print(json.dumps({"real": real if have_real else {}, "sim": sim}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
