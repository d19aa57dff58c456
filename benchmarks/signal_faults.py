"""Electrode faults that do not clip, and false alarms of the signal-quality check.

    python benchmarks/signal_faults.py [--json] [--seeds 11,12] [--data ../shared/datasets/3dc]

1. Every fault type of `hal_sim.signal_faults` x each channel x {rest, closing,
   holding} x seeds, 1.3 s long, in hal_sim with the shipped weights: windows
   from the fault's start to hold (1 = the first window whose newest hop holds
   the start) and the largest commanded servo travel from the start to the
   fault's end (deg).
2. False alarms: the unchanged check over every 3DC test stream (participants
   1-12, channels 0,3,7; limits fitted on each participant's training file by
   `trainer.quality.fit_limits`, the code `trainer fit` runs; each recorded
   file is one stream; a hold is counted when a fault starts outside a hold,
   and a hold ends after HOLD_EXIT_REST_WINDOWS clean windows, rest or not:
   an upper bound), and over long fault-free hal_sim sessions (the whole App).
With --json the last line is one object: {"faults": [{"fault", "channel",
"phase", "windows_to_hold", "travel_after_onset_deg"}, ...], "false_holds_per_min":
{"3dc", "sim"}, "minutes": {"3dc", "sim"}} (seeds and reasons: the table).
"""

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


from device import hand_config  # noqa: E402
from device import quality as dq  # noqa: E402
from hal_sim import signal_faults as sf  # noqa: E402

DATA = ROOT.parent / "shared" / "datasets" / "3dc"
PHASES = {  # script, fault start (s)
    "rest": ("rest:4.0", 1.5),
    "closing": ("rest:1.0,grasp:4.0", 1.25),
    "holding": ("rest:1.0,grasp:5.0", 3.5),
}
FAULT_S = 1.3


def run_fault(model, kind, ch, phase, seed):
    from device.app import App
    from hal_sim.hal import SimHAL
    from hal_sim.scenario import Scenario
    from hal_sim.world import World
    script, t0 = PHASES[phase]
    world = World(seed=seed, scenario=Scenario.parse(script, fs=model.fs), fs=model.fs)
    faults = sf.apply(world, ["%s:ch%d@%gs+%gs" % (kind, ch, t0, FAULT_S)], seed=seed)
    hal = SimHAL(world, block=model.hop)
    app = App(hal, model=model)
    app.start()
    log, ang = [], []
    end = int(round((t0 + FAULT_S + 0.3) * world.fs))
    while world.t < end:
        if app.step():
            log.append((world.t, app.hold, app.bad_channel, dq.REASON_NAMES[app.bad_reason]))
            ang.append((world.t, [a / 10.0 for a in app.angles]))
    d = sf.detection(faults, log, world.fs, model.hop)[0]
    a, b = int(round(t0 * world.fs)), int(round((t0 + FAULT_S) * world.fs))
    before = [v for t, v in ang if t <= a][-1]
    travel = max([max(abs(x - y) for x, y in zip(v, before)) for t, v in ang if a < t <= b] + [0.0])
    return {"fault": kind, "channel": ch, "phase": phase, "seed": seed,
            "windows_to_hold": d["windows_to_hold"], "reason": d["reason"],
            "bad_channel": d["bad_channel"], "travel_after_onset_deg": round(travel, 2)}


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
                        k = "%s:ch%d" % (dq.REASON_NAMES[w], b)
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--seeds", default="11,12")
    ap.add_argument("--data", default=str(DATA))
    ap.add_argument("--sim-seconds", type=float, default=120.0)
    a = ap.parse_args(argv)
    try:
        seeds = [int(v) for v in a.seeds.split(",")]
    except ValueError:
        print("signal_faults.py: error: --seeds must be integers like 11,12", file=sys.stderr)
        return 2
    from hal_sim import session
    model = session.load_weights(None)
    rows = []
    print("%-16s %3s %-8s %4s %8s %-8s %8s" % ("fault", "ch", "phase", "seed", "windows", "reason", "travel"))
    for kind in sf.TYPES:
        for ch in range(model.channels):
            for phase in PHASES:
                for seed in seeds:
                    r = run_fault(model, kind, ch, phase, seed)
                    rows.append(r)
                    print("%-16s %3d %-8s %4d %8s %-8s %7.1f°" % (kind, ch, phase, seed, r["windows_to_hold"],
                                                                  r["reason"], r["travel_after_onset_deg"]), flush=True)
    ok = [r for r in rows if r["windows_to_hold"] is not None and r["windows_to_hold"] <= 2]
    print("detected within 2 windows: %d of %d; worst travel after onset %.1f deg"
          % (len(ok), len(rows), max(r["travel_after_onset_deg"] for r in rows)))
    sh, sm = false_sim(model, seconds=a.sim_seconds)
    data = Path(a.data)
    if data.is_dir():
        th, tm, _ = false_3dc(data)
    else:
        print("3DC data not found at %s: 3DC false alarms skipped" % data)
        th, tm = 0, 0.0
    fr = {"3dc": round(th / tm, 3) if tm else None, "sim": round(sh / sm, 3) if sm else None}
    print("false holds per minute: 3DC %s (%d in %.1f min), sim %s (%d in %.1f min)"
          % (fr["3dc"], th, tm, fr["sim"], sh, sm))
    if a.json:
        keys = ("fault", "channel", "phase", "windows_to_hold", "travel_after_onset_deg")
        print(json.dumps({"faults": [{k: r[k] for k in keys} for r in rows], "false_holds_per_min": fr,
                          "minutes": {"3dc": round(tm, 2), "sim": round(sm, 2)}}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
