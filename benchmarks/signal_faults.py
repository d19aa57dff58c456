"""Electrode faults and signal changes, and false alarms of the signal checks.

    python benchmarks/signal_faults.py [--json] [--seeds 11,12] [--subjects 18,2,3,8,9]
                                       [--kinds all|electrode|change|K1,K2] [--data ../shared/datasets/3dc]
                                       [--no-3dc]

1. Electrode faults (`hal_sim.signal_faults.ELECTRODE_TYPES`) x each channel x
   {rest, closing, holding} x seeds on the shipped default subject, and the
   signal changes of issue 23 (`CHANGE_TYPES`: rising mains, gain x2 and gain
   drift, co-contraction x2 / x3 of the rest EMG, bit flips, swapped and
   shorted leads, a noisy stuck ADC, the armband rotated by one electrode) x
   {rest, closing, holding} on SUBJECTS (the default subject first, and four
   more of `hal_sim.subjects.DEFAULT_SUBJECTS`), first seed, channel 0, each
   FAULT_S long, in hal_sim with the shipped weights (--weights: another
   module, e.g. tests/standins/weights_plausible.py, an earlier regeneration
   with the plausibility block but without the speed and onset blocks). Each run has a
   fault-free twin (same subject, session, script) that places the fault:
   rest at REST_S; closing just after the twin's first window that moves the
   fingers towards the object after the grasp prompt (CLOSING_FALLBACK_S if
   it never does); holding at HOLD_S, once the twin holds the object and the
   user has relaxed (script HOLD_SCRIPT). Per row: windows from the fault's
   start to hold (1 = the first window whose newest hop holds the start),
   travel_after_onset_deg (the largest commanded travel, any servo, from the
   start to the fault's end), unintended_travel_deg (the largest distance of
   a commanded angle, any servo, from the fault's start to its end + 0.3 s,
   outside the span of the posture at onset and the twin's path since then:
   stopping short of the twin is not travel), moving_at_onset (the twin
   changed a commanded angle in the window before the onset), object_dropped
   (the run held the object at or after the onset and not at the end, or
   opened a finger past its contact angle by more than 1 degree while it
   held). Target per row: unintended travel within one slew step per window
   of its servo (hand_config SERVO_SLEW_DDPS x hop) and no object dropped;
   the script exits 1 when a row misses it.
2. False alarms: the quality check alone over every 3DC test stream
   (participants 1-12, channels 0,3,7; limits fitted on each participant's
   training file by `trainer.quality.fit_limits`; a hold ends after
   HOLD_EXIT_REST_WINDOWS clean windows, rest or not: an upper bound), and the
   whole App (signal quality, plausibility, confidence floors) over the same
   streams with the weights `trainer fit` writes for each training file
   (`benchmarks/online_replay.py`'s cache): holds entered per minute (target
   <= 0.1) and the share of windows in hold; and over long fault-free hal_sim
   sessions (the whole App).
With --json the last line is one object: {"faults": [{"fault", "channel",
"phase", "windows_to_hold", "travel_after_onset_deg", "subject",
"moving_at_onset", "object_dropped", "unintended_travel_deg"}, ...],
"false_holds_per_min": {"3dc", "3dc_app", "sim"}, "minutes": {"3dc", "3dc_app", "sim"}}
(seeds and reasons: the table).
"""

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


from device import hand_config  # noqa: E402
from device.safety.plausible_layout import REASON_NAMES  # noqa: E402
from hal_sim import signal_faults as sf  # noqa: E402
from hal_sim.subjects import DEFAULT_SUBJECT, DEFAULT_SUBJECTS  # noqa: E402

DATA = ROOT.parent / "shared" / "datasets" / "3dc"
SUBJECTS = (DEFAULT_SUBJECT,) + tuple(s for s in DEFAULT_SUBJECTS if s != DEFAULT_SUBJECT)[:4]
REST_S = 1.5                # rest phase: fault start (s)
CLOSING_FALLBACK_S = 1.6    # closing phase: fault start when the twin never closes (s)
HOLD_S = 3.5                # holding phase: fault start (s), user relaxed, object held
HOLD_SCRIPT = "rest:1.0,grasp:2.0,rest:6.0"
PHASES = {  # script; the fault start comes from the twin (`onset`)
    "rest": "rest:4.0",
    "closing": "rest:1.0,grasp:4.0",
    "holding": HOLD_SCRIPT,
}
GRASP_PROMPT_S = 1.0        # closing and holding scripts: the grasp prompt (s)
FAULT_S = 1.3
AFTER_S = 0.3               # s observed after the fault's end
FINGERS = 1                 # servo index of the fingers


def _world(model, phase, seed, subject):
    from hal_sim.scenario import Scenario
    from hal_sim.world import World
    return World(seed=seed, scenario=Scenario.parse(PHASES[phase], fs=model.fs), fs=model.fs,
                 subject=subject)


def _run(model, world, end_s, faults=()):
    """Run the App on `world` until end_s: per window (t, hold, bad channel,
    reason, commanded angles deg, horn angles deg, holding)."""
    from device.app import App
    from hal_sim.hal import SimHAL
    hal = SimHAL(world, block=model.hop)
    app = App(hal, model=model)
    app.start()
    rows = []
    end = int(round(end_s * world.fs))
    while world.t < end:
        if app.step():
            rows.append((world.t, app.hold, app.bad_channel, REASON_NAMES[app.bad_reason],
                         [a / 10.0 for a in app.angles], list(world.angles), world.hand.holding))
    return rows


def onset(model, phase, seed, subject):
    """(fault start s, twin rows, twin world) of a phase, from its fault-free twin."""
    world = _world(model, phase, seed, subject)
    end_s = 9.0 if phase == "holding" else 5.0
    rows = _run(model, world, end_s)
    fs = world.fs
    if phase == "rest":
        return REST_S, rows, world
    if phase == "closing":
        g0 = int(round(GRASP_PROMPT_S * fs))
        prev = None
        for t, _, _, _, cmd, _, _ in rows:
            if t > g0 and prev is not None and cmd[FINGERS] != prev[FINGERS]:
                return (t + 1) / fs, rows, world      # just after the first closing window
            prev = cmd
        return CLOSING_FALLBACK_S, rows, world
    held = [t for t, *_r, h in rows if h]
    if held and held[0] / fs + 0.3 > HOLD_S:
        return held[0] / fs + 0.3, rows, world
    return HOLD_S, rows, world


def measure(rows, twin, t0_s, fs, hop, contact):
    """travel_after_onset, unintended travel (deg, and its worst share of the
    servo's slew step), moving_at_onset and object_dropped (see the module doc)."""
    a = int(round(t0_s * fs))
    b = int(round((t0_s + FAULT_S) * fs))
    c_end = int(round((t0_s + FAULT_S + AFTER_S) * fs))
    before = [r for r in rows if r[0] <= a]
    p0 = before[-1][4] if before else rows[0][4]
    travel = max([max(abs(x - y) for x, y in zip(r[4], p0)) for r in rows if a < r[0] <= b] + [0.0])
    tw = {r[0]: r for r in twin}
    lo, hi = list(p0), list(p0)
    worst, share = 0.0, 0.0
    slew = [v * hop / fs / 10.0 for v in hand_config.SERVO_SLEW_DDPS]
    held_any, opened = False, 0.0
    for r in rows:
        t = r[0]
        if t <= a or t > c_end:
            continue
        w = tw.get(t)
        if w is not None:
            lo = [min(x, y) for x, y in zip(lo, w[4])]
            hi = [max(x, y) for x, y in zip(hi, w[4])]
        for i, v in enumerate(r[4]):
            e = max(0.0, lo[i] - v, v - hi[i])
            worst = max(worst, e)
            share = max(share, e / slew[i])
        if r[6]:
            held_any = True
        if held_any:
            for i in range(2):
                opened = max(opened, contact[i] - r[5][i])
    tb = [r for r in twin if r[0] <= a]
    moving = len(tb) >= 2 and tb[-1][4] != tb[-2][4]
    end_held = [r for r in rows if r[0] <= c_end][-1][6]
    dropped = held_any and (not end_held or opened > 1.0)
    return round(travel, 2), round(worst, 2), round(share, 3), bool(moving), bool(dropped)


def run_fault(model, kind, ch, phase, seed, subject=DEFAULT_SUBJECT, twin=None):
    """One row; `twin`: onset(...) of this phase, seed and subject (computed if None)."""
    t0, trows, tworld = twin if twin is not None else onset(model, phase, seed, subject)
    world = _world(model, phase, seed, subject)
    faults = sf.apply(world, ["%s:ch%d@%gs+%gs" % (kind, ch, t0, FAULT_S)], seed=seed)
    rows = _run(model, world, t0 + FAULT_S + AFTER_S)
    d = sf.detection(faults, [r[:4] for r in rows], world.fs, model.hop)[0]
    contact = [world.hand.contact_deg(i) for i in range(2)]
    travel, unint, share, moving, dropped = measure(rows, trows, t0, world.fs, model.hop, contact)
    return {"fault": kind, "channel": ch, "phase": phase, "seed": seed, "subject": subject,
            "onset_s": round(t0, 3), "windows_to_hold": d["windows_to_hold"], "reason": d["reason"],
            "bad_channel": d["bad_channel"], "travel_after_onset_deg": travel,
            "unintended_travel_deg": unint, "slew_share": share, "moving_at_onset": moving,
            "object_dropped": dropped, "ok": share <= 1.0 and not dropped}


def false_3dc(data, channels=(0, 3, 7)):
    from trainer import quality as tq
    from trainer.recording import load_recording
    holds, windows, per = 0, 0, {}
    for p in range(1, 13):
        tr, te = data / ("p%02d_train.npz" % p), data / ("p%02d_test.npz" % p)
        if not (tr.exists() and te.exists()):
            continue
        r, t = load_recording(tr), load_recording(te)
        fields, _ = tq.fit_limits([r], list(channels), 128, 64, r.fs, r.adc_min, r.adc_max)
        lim = tq.flat(fields)
        n_h, n_w, why = 0, 0, {}
        for s, n, _ in tq.segments(t):
            if n < 128:
                continue
            _, _, bad, reason = tq.segment_stats(t.emg[s:s + n][:, list(channels)], 128, 64, t.fs,
                                                 t.adc_min, t.adc_max, limits=lim)
            hold, clean = False, 0
            for b, w in zip(bad, reason):
                if b >= 0:
                    clean = 0
                    if not hold:
                        hold = True
                        n_h += 1
                        k = "%s:ch%d" % (REASON_NAMES[w], b)
                        why[k] = why.get(k, 0) + 1
                elif hold:
                    clean += 1
                    if clean >= hand_config.HOLD_EXIT_REST_WINDOWS:
                        hold = False
            n_w += len(bad)
        mins = n_w * 64 / t.fs / 60
        per["p%02d" % p] = {"holds": n_h, "minutes": round(mins, 2), "reasons": why}
        print("3dc p%02d: %d false holds in %.2f min %s" % (p, n_h, mins, why or ""), flush=True)
        holds += n_h
        windows += mins
    return holds, windows, per


def false_sim(model, seeds=(21, 22, 23), seconds=120.0):
    from hal_sim import session
    from hal_sim.scenario import Scenario
    from hal_sim.world import World
    holds, mins = 0, 0.0
    for s in seeds:
        world = World(seed=s, scenario=Scenario(fs=model.fs).fitted(seconds), fs=model.fs)
        app, log = session.run_inprocess(world, seconds, model=model)
        holds += app.faults
        mins += seconds / 60
        print("sim seed %d: %d false holds in %.1f min" % (s, app.faults, seconds / 60), flush=True)
    return holds, mins


def false_3dc_app(data, channels="0,3,7", weights=None, log=print):
    """Holds the whole App enters on every 3DC test stream (each recorded
    segment replayed from a fresh start, `online_replay.replay`'s way), with
    the weights `trainer fit` writes for the participant's training file
    (`weights(name, train)` -> module path; default: online_replay's cache).
    Returns (holds, minutes, windows in hold, windows, per participant)."""
    from benchmarks import online_replay as orp
    from device.app import App
    from device.model import load_model
    from trainer import export
    from trainer.recording import load_recordings
    holds, mins, held, wins, per = 0, 0.0, 0, 0, {}
    for name, tr, te in orp.pairs(str(data)):
        path = weights(name, tr) if weights else orp.fit_cached(tr, channels)[0]
        model = load_model(export.load_weights_module(path))
        rec = load_recordings([te])[0]
        chs = list(model.electrodes)
        n_h, n_w, n_held, why = 0, 0, 0, {}
        for s0, n in zip(rec.segment_starts, rec.segment_lengths):
            hal = orp.ReplayHAL(rec.emg[s0:s0 + n][:, chs], int(model.fs), model.adc_min, model.adc_max,
                                model.hop)
            app = App(hal, model=model)
            app.start()
            was = False
            while True:
                if app.step():
                    n_w += 1
                    if app.hold:
                        n_held += 1
                        if not was:
                            n_h += 1
                            k = "%s:ch%d" % (REASON_NAMES[app.bad_reason], app.bad_channel)
                            why[k] = why.get(k, 0) + 1
                    was = app.hold
                elif hal.done and not app.clf.ring.ready():
                    break
        m = n_w * model.hop / model.fs / 60
        per[name] = {"holds": n_h, "minutes": round(m, 2), "held_share": round(n_held / max(1, n_w), 4),
                     "reasons": why}
        log("3dc %s (App): %d holds in %.2f min, %.2f %% of windows in hold %s"
            % (name, n_h, m, 100.0 * n_held / max(1, n_w), why or ""))
        holds += n_h
        mins += m
        held += n_held
        wins += n_w
    return holds, mins, held, wins, per


def _kinds(spec):
    if spec == "all":
        return sf.TYPES
    if spec == "electrode":
        return sf.ELECTRODE_TYPES
    if spec == "change":
        return sf.CHANGE_TYPES
    k = tuple(v for v in spec.split(",") if v)
    for v in k:
        if v not in sf.TYPES:
            raise ValueError("unknown fault %r (known: %s)" % (v, ", ".join(sf.TYPES)))
    return k


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--seeds", default="11,12")
    ap.add_argument("--subjects", default=",".join(map(str, SUBJECTS)))
    ap.add_argument("--kinds", default="all", help="all, electrode, change or a list of fault types")
    ap.add_argument("--phases", default=",".join(PHASES))
    ap.add_argument("--data", default=str(DATA))
    ap.add_argument("--no-3dc", action="store_true", help="skip the 3DC false-alarm streams")
    ap.add_argument("--sim-seconds", type=float, default=120.0)
    ap.add_argument("--weights", default=None, help="weights module (default: the shipped device/trained/weights.py)")
    a = ap.parse_args(argv)
    try:
        seeds = [int(v) for v in a.seeds.split(",")]
        subjects = [int(v) for v in a.subjects.split(",")]
        kinds = _kinds(a.kinds)
        phases = [v for v in a.phases.split(",") if v]
        for v in phases:
            if v not in PHASES:
                raise ValueError("unknown phase %r (known: %s)" % (v, ", ".join(PHASES)))
    except ValueError as e:
        print("signal_faults.py: error: %s (--seeds and --subjects are integers like 11,12)" % e, file=sys.stderr)
        return 2
    from hal_sim import session
    try:
        model = session.load_weights(a.weights)
    except Exception as e:
        print("signal_faults.py: error: %s" % e, file=sys.stderr)
        return 2
    rows = []
    twins = {}
    print("%-16s %3s %-8s %4s %4s %6s %8s %-8s %8s %8s %6s %5s" % (
        "fault", "ch", "phase", "subj", "seed", "onset", "windows", "reason", "travel", "unint", "moving",
        "drop"))
    for kind in kinds:
        electrode = kind in sf.ELECTRODE_TYPES
        for subject in ([DEFAULT_SUBJECT] if electrode else subjects):
            for ch in (range(model.channels) if electrode else [0]):
                for phase in phases:
                    for seed in (seeds if electrode else seeds[:1]):
                        key = (phase, seed, subject)
                        if key not in twins:
                            twins[key] = onset(model, phase, seed, subject)
                        r = run_fault(model, kind, ch, phase, seed, subject, twins[key])
                        rows.append(r)
                        print("%-16s %3d %-8s %4d %4d %6.3f %8s %-8s %7.1f° %7.1f° %6s %5s%s" % (
                            kind, ch, phase, subject, seed, r["onset_s"], r["windows_to_hold"], r["reason"],
                            r["travel_after_onset_deg"], r["unintended_travel_deg"], r["moving_at_onset"],
                            r["object_dropped"], "" if r["ok"] else "  MISSED"), flush=True)
    ok = [r for r in rows if r["windows_to_hold"] is not None and r["windows_to_hold"] <= 2]
    missed = [r for r in rows if not r["ok"]]
    closing = [r for r in rows if r["phase"] == "closing"]
    print("detected within 2 windows: %d of %d; worst travel after onset %.1f deg; worst unintended travel "
          "%.1f deg; rows missing the target: %d; closing rows moving at onset: %d of %d"
          % (len(ok), len(rows), max([r["travel_after_onset_deg"] for r in rows] + [0.0]),
             max([r["unintended_travel_deg"] for r in rows] + [0.0]), len(missed),
             sum(r["moving_at_onset"] for r in closing), len(closing)))
    sh, sm = false_sim(model, seconds=a.sim_seconds) if a.sim_seconds > 0 else (0, 0.0)
    data = Path(a.data)
    th = tm = ah = am = 0
    if data.is_dir() and not a.no_3dc:
        th, tm, _ = false_3dc(data)
        ah, am, held, wins, _ = false_3dc_app(data)
        print("3DC (App): %d holds in %.1f min, %.2f %% of windows in hold" % (ah, am, 100.0 * held / max(1, wins)))
    elif not a.no_3dc:
        print("3DC data not found at %s: 3DC false alarms skipped" % data)
    fr = {"3dc": round(th / tm, 3) if tm else None, "3dc_app": round(ah / am, 3) if am else None,
          "sim": round(sh / sm, 3) if sm else None}
    print("false holds per minute: 3DC quality check %s (%d in %.1f min), 3DC App %s (%d in %.1f min), "
          "sim %s (%d in %.1f min)" % (fr["3dc"], th, tm, fr["3dc_app"], ah, am, fr["sim"], sh, sm))
    if a.json:
        keys = ("fault", "channel", "phase", "windows_to_hold", "travel_after_onset_deg", "subject",
                "moving_at_onset", "object_dropped", "unintended_travel_deg")
        print(json.dumps({"faults": [{k: r[k] for k in keys} for r in rows], "false_holds_per_min": fr,
                          "minutes": {"3dc": round(tm, 2), "3dc_app": round(am, 2), "sim": round(sm, 2)}}))
    bad_3dc = fr["3dc_app"] is not None and fr["3dc_app"] > FALSE_HOLDS_MAX_PER_MIN
    return 1 if missed or bad_3dc else 0


FALSE_HOLDS_MAX_PER_MIN = 0.1   # target: holds of the whole App per minute on the 3DC test streams


if __name__ == "__main__":
    sys.exit(main())
