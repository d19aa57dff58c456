"""Which seeds make the default simulated population (hal_sim.subjects.DEFAULT_SUBJECTS).

    python benchmarks/sim_population.py [--candidates 1-40] [--keep 12]
        [--jobs 2] [--data ../shared/datasets/3dc] [--screened FILE] [--json]

Every candidate seed runs SCREEN_SESSIONS sessions of the realism protocol
(`sim_realism.py`: train on 4 cycles, test on 4 more) with screening seeds
of their own (SCREEN_BASE, SCREEN_STEP apart; the report's are REPORT_SEED_BASE +
k x SESSION_SEED_STEP, so no session is scored twice). A candidate is kept
when the median of its screening sessions lies inside the 12 3DC
participants' range on every measure of the report (from 0 for the
distances in FLOOR_ZERO). The population is the `--keep` kept seeds with
the most margin (`choose`): starting from the first `--keep` in seed order,
single swaps with the other kept seeds while they raise the population's
slacks over the measures (worst first, then the next worst ...), a measure's
slack being the smaller of (its
median's tolerance left) / tolerance and (the distance of its lowest and
highest member inside the 3DC range; not the low end when it is 0, a rate's
or distance's floor) / the measure's session noise (the pooled sd of a
candidate's single screening sessions). So a population
picked on screening sessions still passes on the report's fresh ones.
The default subject is the population's seed whose screening
accuracy is nearest the 3DC median among those that `python -m hal_sim
--fast --subject N` never holds on the ADC's rail at the subject's fitted
front-end gain (`hal_sim.fitting`; at the paper's 1000 half the population
reaches the rail). Prints one line per candidate (kept, or the measures
outside), the population and its worst slacks; with --json the last line is
{"population": [...], "default_subject": N, "candidates": {seed: {...}},
"real": {...}, "real_minutes": [...]}; `--screened FILE` reads such a line
(the screening of an earlier run) instead of screening again.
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


def tolerances(real, real_minutes):
    """Per key: the report's tolerance of the sim median (sim_realism.within)."""
    tol = {}
    for k in sr.KEYS:
        if k == "rest_false_onsets_per_min":
            tol[k] = sr.onset_tolerance(real_minutes)
        elif k in sr.TOL_ABS:
            tol[k] = sr.TOL_ABS[k]
        else:
            tol[k] = sr.TOL_REL * abs(statistics.median([v for v in real[k] if v is not None]))
    return tol


def session_noise(sessions):
    """Per key: the pooled within-candidate sd of single screening sessions
    ({seed: [session measures]}), the scale on which a candidate's figure
    moves from one set of sessions to another (the difference of two medians
    of 3 has about 0.95 x this sd)."""
    noise = {}
    for k in sr.KEYS:
        var, dof = 0.0, 0
        for runs in sessions.values():
            v = [float(r[k]) for r in runs if r[k] is not None and np.isfinite(float(r[k]))]
            if len(v) > 1:
                var += float(np.var(v, ddof=1)) * (len(v) - 1)
                dof += len(v) - 1
        noise[k] = float(np.sqrt(var / dof)) if dof and var > 0 else float("inf")
    return noise


def slacks(pop, med, real, tol, noise):
    """[(slack, key)] of population `pop` per measure, worst first (see the
    module docstring); a slack >= 0 passes on the screening figures `med`."""
    out = []
    for k in sr.KEYS:
        r = [v for v in real[k] if v is not None and np.isfinite(v)]
        v = [med[s][k] for s in pop if med[s][k] is not None and np.isfinite(med[s][k])]
        if not r or not v:
            continue
        lo = 0.0 if k in sr.FLOOR_ZERO else min(r)
        room = [max(r) - max(v)] + ([min(v) - lo] if lo != 0.0 else [])   # 0: a rate's or distance's floor
        mid = (tol[k] - abs(statistics.median(v) - statistics.median(r))) / tol[k]
        out.append((min(min(room) / noise[k], mid), k))
    return sorted(out)


def choose(kept, size, med, real, tol, noise):
    """`size` of the `kept` seeds: the first `size`, then the single swap with
    a kept seed outside that raises the slacks most, compared worst first
    (the worst, then the next ...; ties: the first swap in seed order), until
    none raises them."""
    def score(p):
        return [round(v, 9) for v, _ in slacks(p, med, real, tol, noise)]

    pop = sorted(kept[:size])
    best = score(pop)
    while True:
        move = None
        for i in range(len(pop)):
            for s in kept:
                if s in pop:
                    continue
                trial = sorted(pop[:i] + [s] + pop[i + 1:])
                sc = score(trial)
                if sc > best:
                    best, move = sc, trial
        if move is None:
            return pop
        pop = move


def hold_windows(subject):
    """Windows the hand spends holding in `python -m hal_sim --fast --subject N
    --gain G` (default script) at the subject's fitted front-end gain G
    (`hal_sim.fitting`), with the shipped weights minus their per-user
    QUALITY_* limits (fitted on another subject at another gain), so only
    hand_config's rail and flat rules hold: `gain_fitting.rail_holds`."""
    import gain_fitting
    return gain_fitting.rail_holds(subject)


def screen(cands, data, jobs):
    """({seed: [its screening sessions' measures]}, 3DC {key: [per participant]},
    3DC counted rest minutes per participant)."""
    from concurrent.futures import ProcessPoolExecutor
    real = {k: [] for k in sr.KEYS}
    minutes, per = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        work = [("real", p, data, tmp) for p in range(1, 13)]
        work += [("sim", s, b, data, tmp) for s in cands for b in screen_bases()]
        with ProcessPoolExecutor(jobs) as ex:
            for job, r in ex.map(sr._job, work):
                if job[0] == "real":
                    for k in sr.KEYS:
                        v = float(r[k])
                        real[k].append(v if np.isfinite(v) else None)
                    minutes.append(r["_rest_minutes"])
                else:
                    per.setdefault(job[1], []).append({k: (float(v) if np.isfinite(float(v)) else None)
                                                       for k, v in r.items()})
    return per, real, minutes


def load_screened(path, cands):
    """The screening of an earlier `--json` run (UsageError if unusable)."""
    try:
        with open(path) as f:
            d = json.loads(f.read().strip().splitlines()[-1])
        per = {int(s): c["sessions"] for s, c in d["candidates"].items() if int(s) in cands}
        real, minutes = d["real"], d["real_minutes"]
    except (OSError, ValueError, KeyError, TypeError, IndexError, AttributeError) as e:
        raise UsageError("--screened %s: not the --json line of sim_population.py (%s)" % (path, e))
    missing = [s for s in cands if s not in per]
    if missing:
        raise UsageError("--screened %s: no screening for seeds %s" % (path, ",".join(map(str, missing[:5]))))
    return per, real, minutes


def main(argv=None):
    ap = Parser(prog="benchmarks/sim_population.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=sr.DEFAULT_DATA, help="3DC folder (default %(default)s)")
    ap.add_argument("--candidates", default="1-40", help="candidate seeds (default %(default)s)")
    ap.add_argument("--keep", type=int, default=12, help="population size (default %(default)s)")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                    help="worker processes (default %(default)s)")
    ap.add_argument("--screened", metavar="FILE", help="reuse the screening of an earlier --json run")
    ap.add_argument("--json", action="store_true", help="last line: the population and every candidate")
    try:
        a = ap.parse_args(argv)
        cands = int_span(a.candidates, 0, 10 ** 5, "--candidates")
        at_least(a.keep, 1, "--keep")
        at_least(a.jobs, 1, "--jobs")
        if a.screened:
            per, real, minutes = load_screened(a.screened, cands)
        elif not all(os.path.isfile(os.path.join(a.data, "p%02d_train.npz" % p)) for p in range(1, 13)):
            raise UsageError("--data %s: no 3DC recordings there (p01_train.npz ...)" % a.data)
    except (UsageError, ValueError) as e:
        print("benchmarks/sim_population.py: error: %s" % e, file=sys.stderr)
        return EXIT_USAGE
    if not a.screened:
        per, real, minutes = screen(cands, a.data, a.jobs)
    result, kept, med = {}, [], {}
    for s in cands:
        m = sr.subject_median([{k: (np.nan if r[k] is None else r[k]) for k in r} for r in per[s]])
        med[s] = {k: (round(m[k], 4) if np.isfinite(m[k]) else None) for k in sr.KEYS}
        out = outside(m, real)
        result[s] = {"kept": not out, "outside": {k: round(v, 4) for k, v in out}, "median": med[s],
                     "sessions": per[s]}
        if not out:
            kept.append(s)
        print("seed %3d: %s" % (s, "kept" if not out else "outside " + ", ".join(
            "%s %.3g" % kv for kv in out)))
    if len(kept) < a.keep:
        print("only %d of %d candidates kept (wanted %d): give more --candidates" % (len(kept), len(cands), a.keep))
    tol, noise = tolerances(real, minutes), session_noise(per)
    pop = choose(kept, a.keep, med, real, tol, noise)
    first = slacks(kept[:a.keep], med, real, tol, noise)
    chosen = slacks(pop, med, real, tol, noise)
    target = statistics.median([v for v in real["raw_accuracy"] if v is not None])
    for s in pop:
        result[s]["hold_windows"] = hold_windows(s)
    unclipped = [s for s in pop if result[s]["hold_windows"] == 0]
    default = min(unclipped, key=lambda s: abs(result[s]["median"]["raw_accuracy"] - target)) if unclipped else None
    print("hold windows in python -m hal_sim --fast --subject N (the rail at the fitted gain): %s" % ", ".join(
        "%d: %d" % (s, result[s]["hold_windows"]) for s in pop))
    print("worst slacks: first %d kept %s; chosen %s" % (
        len(kept[:a.keep]), ", ".join("%s %.2f" % (k, v) for v, k in first[:3]),
        ", ".join("%s %.2f" % (k, v) for v, k in chosen[:3])))
    print("population (%d of %d candidates kept, %d chosen): %s" % (len(kept), len(cands), len(pop),
                                                                  ", ".join(map(str, pop))))
    print("default subject (screening accuracy nearest the 3DC median %.3f, no hold window): %s"
          % (target, default))
    if a.json:
        print(json.dumps({"population": pop, "default_subject": default, "candidates": result,
                          "real": real, "real_minutes": minutes}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
