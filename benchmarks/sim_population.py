"""Which seeds make the default simulated population (hal_sim.subjects.DEFAULT_SUBJECTS).

    python benchmarks/sim_population.py [--candidates 1-30] [--keep 12]
        [--jobs 2] [--data ../shared/datasets/3dc] [--json]

Every candidate seed runs SCREEN_SESSIONS sessions of the realism protocol
(`sim_realism.py`: train on 4 cycles, test on 4 more) with screening seeds
of their own (SCREEN_BASE, SCREEN_STEP apart; the report's are SEED_BASE +
k x SESSION_SEED_STEP, so no session is scored twice). A candidate is kept
when the median of its screening sessions lies inside the 12 3DC
participants' range on every measure of the report (from 0 for the
distances in FLOOR_ZERO). The population is the first `--keep` kept seeds in
seed order; the default subject is the population's seed whose screening
accuracy is nearest the 3DC median among those that `python -m hal_sim
--fast --subject N` never holds on the ADC's rail at the subject's fitted
front-end gain (`hal_sim.fitting`; at the paper's 1000 half the population
reaches the rail). Prints one line per candidate (kept, or the measures
outside) and the population; with --json the last line is
{"population": [...], "default_subject": N, "candidates": {seed: {...}}}.
"""

import json
import os
import statistics
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "benchmarks"))

import numpy as np  # noqa: E402

import sim_realism as sr  # noqa: E402
from host.checks import EXIT_USAGE, Parser, UsageError, at_least, int_span  # noqa: E402

SCREEN_BASE = 21000          # seeds of a candidate's first screening session
SCREEN_STEP = 2000           # ... and of its next ones
SCREEN_SESSIONS = 3


def screen_bases(n=SCREEN_SESSIONS):
    return [SCREEN_BASE + SCREEN_STEP * k for k in range(n)]


def outside(med, real):
    """Keys whose value in `med` lies outside the 3DC range (list of (key, value))."""
    out = []
    for k in sr.KEYS:
        r = [v for v in real[k] if v is not None and np.isfinite(v)]
        v = med[k]
        if not r or not np.isfinite(v):
            continue
        lo = 0.0 if k in sr.FLOOR_ZERO else min(r)
        if not lo - 1e-9 <= v <= max(r) + 1e-9:
            out.append((k, v))
    return out


def hold_windows(subject):
    """Windows the hand spends holding in `python -m hal_sim --fast --subject N
    --gain G` (default script) at the subject's fitted front-end gain G
    (`hal_sim.fitting`), with the shipped weights minus their per-user
    QUALITY_* limits (fitted on another subject at another gain), so only
    hand_config's rail and flat rules hold: `gain_fitting.rail_holds`."""
    import gain_fitting
    return gain_fitting.rail_holds(subject)


def main(argv=None):
    ap = Parser(prog="benchmarks/sim_population.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=sr.DEFAULT_DATA, help="3DC folder (default %(default)s)")
    ap.add_argument("--candidates", default="1-30", help="candidate seeds (default %(default)s)")
    ap.add_argument("--keep", type=int, default=12, help="population size (default %(default)s)")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                    help="worker processes (default %(default)s)")
    ap.add_argument("--json", action="store_true", help="last line: the population and every candidate")
    try:
        a = ap.parse_args(argv)
        cands = int_span(a.candidates, 0, 10 ** 5, "--candidates")
        at_least(a.keep, 1, "--keep")
        at_least(a.jobs, 1, "--jobs")
        if not all(os.path.isfile(os.path.join(a.data, "p%02d_train.npz" % p)) for p in range(1, 13)):
            raise UsageError("--data %s: no 3DC recordings there (p01_train.npz ...)" % a.data)
    except (UsageError, ValueError) as e:
        print("benchmarks/sim_population.py: error: %s" % e, file=sys.stderr)
        return EXIT_USAGE
    from concurrent.futures import ProcessPoolExecutor
    bases = screen_bases()
    real = {k: [] for k in sr.KEYS}
    per = {}
    with tempfile.TemporaryDirectory() as tmp:
        jobs = [("real", p, a.data, tmp) for p in range(1, 13)]
        jobs += [("sim", s, b, a.data, tmp) for s in cands for b in bases]
        with ProcessPoolExecutor(a.jobs) as ex:
            for job, r in ex.map(sr._job, jobs):
                if job[0] == "real":
                    for k in sr.KEYS:
                        real[k].append(float(r[k]))
                else:
                    per.setdefault(job[1], []).append(r)
    result, kept = {}, []
    for s in cands:
        med = sr.subject_median(per[s])
        out = outside(med, real)
        result[s] = {"kept": not out, "outside": {k: round(v, 4) for k, v in out},
                     "median": {k: (round(med[k], 4) if np.isfinite(med[k]) else None) for k in sr.KEYS}}
        if not out:
            kept.append(s)
        print("seed %3d: %s" % (s, "kept" if not out else "outside " + ", ".join(
            "%s %.3g" % kv for kv in out)))
    pop = kept[:a.keep]
    if len(pop) < a.keep:
        print("only %d of %d candidates kept (wanted %d): give more --candidates" % (len(kept), len(cands), a.keep))
    target = statistics.median(real["raw_accuracy"])
    for s in pop:
        result[s]["hold_windows"] = hold_windows(s)
    unclipped = [s for s in pop if result[s]["hold_windows"] == 0]
    default = min(unclipped, key=lambda s: abs(result[s]["median"]["raw_accuracy"] - target)) if unclipped else None
    print("hold windows in python -m hal_sim --fast --subject N (the rail at the fitted gain): %s" % ", ".join(
        "%d: %d" % (s, result[s]["hold_windows"]) for s in pop))
    print("population (%d of %d candidates kept, first %d): %s" % (len(kept), len(cands), len(pop),
                                                                   ", ".join(map(str, pop))))
    print("default subject (screening accuracy nearest the 3DC median %.3f, no hold window): %s"
          % (target, default))
    if a.json:
        print(json.dumps({"population": pop, "default_subject": default, "candidates": result}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
