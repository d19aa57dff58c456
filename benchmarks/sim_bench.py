"""Benchmark of the simulator with the device application: accuracy, onset
delay and simulation speed over seeds, under CPython and under micropython.

    python benchmarks/sim_bench.py [--seeds 1-5] [--weights FILE] [--no-micropython] [--json]

For each seed: the default scenario (`hal_sim.scenario.DEFAULT_STEPS`) on the
default subject (prompted, as `python -m hal_sim` runs it), run as fast as possible (1) in-process under CPython with the
DMA-style ring writes (the default of `python -m hal_sim`), (2) the same with
one `ring.push_frame` per sample, (3) inside `micropython` through
`hal_sim.bridge` (decisions compared with (1)). Also the world alone (EMG,
hand, sensors, no device code). Speeds are simulated seconds per wall
second of wall time, and per CPU second (this process plus the micropython
child), which other load on the machine does not change; the 1-minute load
average is printed with them.
"""

import argparse
import json
import os
import resource
import statistics
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402

from hal_sim import session  # noqa: E402
from host.checks import UsageError, int_span  # noqa: E402
from hal_sim.scenario import Scenario  # noqa: E402
from hal_sim.subjects import DEFAULT_SUBJECT  # noqa: E402
from hal_sim.world import World  # noqa: E402


def _cpu():
    """CPU seconds of this process and its finished children (the micropython run)."""
    me = resource.getrusage(resource.RUSAGE_SELF)
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + ch.ru_utime + ch.ru_stime


def run_cpython(model, seed, push):
    world = World(seed=seed, scenario=Scenario(fs=model.fs), fs=model.fs, prompted=True)
    c0, t0 = _cpu(), time.perf_counter()
    _, log = session.run_inprocess(world, world.scenario.seconds, model=model, push=push)
    wall, cpu = time.perf_counter() - t0, _cpu() - c0
    res = session.summarize(world, log, model.class_names, wall)
    res["speed_per_cpu_s"] = round(world.seconds / cpu, 1)
    return res, log


def run_micropython(model, seed, weights):
    from hal_sim import bridge
    world = World(seed=seed, scenario=Scenario(fs=model.fs), fs=model.fs, prompted=True)
    c0, t0 = _cpu(), time.perf_counter()
    log = bridge.run_session(world, world.scenario.seconds, weights=weights, block=model.hop)
    wall, cpu = time.perf_counter() - t0, _cpu() - c0
    res = session.summarize(world, log, model.class_names, wall)
    res["speed_per_cpu_s"] = round(world.seconds / cpu, 1)     # both processes together
    return res, log


def world_only(model, seed):
    world = World(seed=seed, scenario=Scenario(fs=model.fs), fs=model.fs, prompted=True)
    for i in range(3):
        world.set_servo_pulse(i, 1500)
    n = int(world.scenario.seconds * world.fs) // model.hop
    t0 = time.perf_counter()
    for _ in range(n):
        world.advance(model.hop)
        for r in range(3):
            world.fsr_counts(r)
    return world.seconds / (time.perf_counter() - t0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="1-5", help="seeds, e.g. 1-5 or 1,3,7 (default %(default)s)")
    ap.add_argument("--weights", default=None, help="weights module (default: device/trained/weights.py)")
    ap.add_argument("--no-micropython", action="store_true", help="skip the micropython runs")
    ap.add_argument("--json", action="store_true", help="last line: one JSON object")
    a = ap.parse_args(argv)
    try:
        seeds = int_span(a.seeds, 0, 2 ** 31 - 1, "--seeds")
    except UsageError as e:
        print("sim_bench.py: error: %s" % e, file=sys.stderr)
        return 2
    model = session.load_weights(a.weights)
    rows = []
    print("default scenario %.1f s, subject %s, weights %s; load average %.2f"
          % (Scenario(fs=model.fs).seconds, DEFAULT_SUBJECT, a.weights or "device/trained/weights.py", os.getloadavg()[0]))
    print("%5s %9s %9s %8s %8s %7s %6s %9s %9s %9s %6s" % (
        "seed", "accuracy", "acc(all)", "delay", "rawdelay", "missed", "false", "x(dma)", "x(frame)",
        "x(mpy)", "same"))
    for s in seeds:
        r, log = run_cpython(model, s, "dma")
        rf, _ = run_cpython(model, s, "frame")
        row = {"seed": s, "decision_accuracy": r["decision_accuracy"],
               "decision_accuracy_all_windows": r["decision_accuracy_all_windows"],
               "median_onset_delay_ms": r["median_onset_delay_ms"],
               "median_raw_onset_delay_ms": r["median_raw_onset_delay_ms"],
               "onsets_missed": r["onsets_missed"], "servo_limit_violations": r["servo_limit_violations"],
               "false_movements": r["false_movements"],
               "false_movements_per_min": r["false_movements_per_min"],
               "speed_cpython_dma": r["speed_x_realtime"], "speed_cpython_frame": rf["speed_x_realtime"],
               "speed_cpython_dma_per_cpu_s": r["speed_per_cpu_s"],
               "speed_cpython_frame_per_cpu_s": rf["speed_per_cpu_s"]}
        if not a.no_micropython:
            rm, logm = run_micropython(model, s, a.weights)
            am, ac = logm.arrays(), log.arrays()
            row["speed_micropython"] = rm["speed_x_realtime"]
            row["speed_micropython_per_cpu_s"] = rm["speed_per_cpu_s"]
            row["same_decisions"] = bool(len(am["t"]) == len(ac["t"])
                                         and np.array_equal(am["decision"], ac["decision"])
                                         and np.array_equal(am["raw"], ac["raw"]))
        rows.append(row)
        print("%5d %8.1f%% %8.1f%% %6s ms %5s ms %7d %6d %8.0fx %8.0fx %8s %6s" % (
            s, 100 * row["decision_accuracy"], 100 * row["decision_accuracy_all_windows"],
            row["median_onset_delay_ms"], row["median_raw_onset_delay_ms"], row["onsets_missed"],
            row["false_movements"],
            row["speed_cpython_dma"], row["speed_cpython_frame"],
            "%.0fx" % row["speed_micropython"] if "speed_micropython" in row else "-",
            row.get("same_decisions", "-")))
    wo = world_only(model, seeds[0])
    med = lambda k: statistics.median(r[k] for r in rows if r.get(k) is not None)  # noqa: E731
    summary = {
        "seeds": seeds,
        "decision_accuracy_median": med("decision_accuracy"),
        "decision_accuracy_min": min(r["decision_accuracy"] for r in rows),
        "median_onset_delay_ms_median": med("median_onset_delay_ms"),
        "onsets_missed": sum(r["onsets_missed"] for r in rows),
        "false_movements": sum(r["false_movements"] for r in rows),
        "false_movements_per_min_mean": round(statistics.mean(r["false_movements_per_min"] for r in rows), 2),
        "speed_cpython_dma_median": med("speed_cpython_dma"),
        "speed_cpython_frame_median": med("speed_cpython_frame"),
        "speed_cpython_dma_per_cpu_s_median": med("speed_cpython_dma_per_cpu_s"),
        "speed_cpython_frame_per_cpu_s_median": med("speed_cpython_frame_per_cpu_s"),
        "speed_world_only": round(wo, 1),
        "load_average": os.getloadavg()[0],
        "rows": rows,
    }
    if not a.no_micropython:
        summary["speed_micropython_median"] = med("speed_micropython")
        summary["speed_micropython_per_cpu_s_median"] = med("speed_micropython_per_cpu_s")
        summary["same_decisions_all"] = all(r["same_decisions"] for r in rows)
    print("median over seeds: accuracy %.1f %% (min %.1f %%), onset delay %.0f ms; %d onsets missed, "
          "%d false movements (mean %.2f/min); speed CPython %.0fx (push_frame %.0fx)%s; world alone %.0fx"
          % (100 * summary["decision_accuracy_median"], 100 * summary["decision_accuracy_min"],
             summary["median_onset_delay_ms_median"], summary["onsets_missed"],
             summary["false_movements"], summary["false_movements_per_min_mean"],
             summary["speed_cpython_dma_median"],
             summary["speed_cpython_frame_median"],
             ", micropython %.0fx, same decisions: %s" % (summary["speed_micropython_median"],
                                                          summary["same_decisions_all"])
             if not a.no_micropython else "", wo))
    print("per CPU second (independent of other load): CPython %.0fx (push_frame %.0fx)%s"
          % (summary["speed_cpython_dma_per_cpu_s_median"], summary["speed_cpython_frame_per_cpu_s_median"],
             ", micropython + bridge %.0fx" % summary["speed_micropython_per_cpu_s_median"]
             if not a.no_micropython else ""))
    if a.json:
        print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
