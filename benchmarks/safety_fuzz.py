"""Stateful safety fuzzer, the long run (`hal_sim.fuzz`): hypothesis searches
sequences of classifier outputs, link commands, malformed frames, HIL
sessions, resets, power cuts (also mid store write), a full flash, stalls and
driver exceptions for a violation of each safety invariant, and shrinks each
one it finds to a minimal sequence.

    python benchmarks/safety_fuzz.py --steps N [--seed S] [--jobs J] [--json]

`--steps`: at least this many rules in all, shared equally between the
invariants and the seeds (the minimizer's replays not counted); `--seed`: a
search seed (default: derandomized, the same search every time); `--jobs`:
J independent searches, seeds S, S+1, ... S+J-1 (without --seed: the
derandomized one, then 1 .. J-1), in J worker processes. Prints one line per
invariant; with --json the last line is
{"steps": int, "sequences": int, "invariants": [str, ...], "seeds": [int or null, ...],
 "violations": [{"invariant": str, "sequence": [...], "detail": str, "seed": int or null}]}.
Exits 1 when any invariant was violated, 2 on a command-line mistake.
"""

import json
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)
MAX_JOBS = 64               # --jobs bound (worker processes)


def main(argv=None):
    from host.checks import Parser, UsageError
    ap = Parser(prog="python benchmarks/safety_fuzz.py", description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=2000, help="rules to run in all (default 2000)")
    ap.add_argument("--seed", type=int, default=None, help="search seed (default: derandomized)")
    ap.add_argument("--jobs", type=int, default=1, help="independent seeds, one worker process each (default 1)")
    ap.add_argument("--json", action="store_true", help="last stdout line: one JSON object")
    try:
        a = ap.parse_args(argv)
        if a.steps < 1:
            raise UsageError("--steps must be at least 1, got %d" % a.steps)
        if not 1 <= a.jobs <= MAX_JOBS:
            raise UsageError("--jobs must be 1..%d, got %d" % (MAX_JOBS, a.jobs))
    except UsageError as e:             # a command-line mistake: one line, exit 2
        ap.exit(2, "%s: %s\n" % (ap.prog, e))
    from hal_sim import fuzz
    t0 = time.time()
    r = fuzz.run(steps=a.steps, seed=a.seed, jobs=a.jobs)
    bad = {v["invariant"]: v for v in r["violations"]}
    print("safety fuzz: %d rules, %d sequences, seeds %s, %d jobs, %.0f s"
          % (r["steps"], r["sequences"], ", ".join("derandomized" if s is None else str(s) for s in r["seeds"]),
             a.jobs, time.time() - t0))
    for name in r["invariants"]:
        v = bad.get(name)
        if v is None:
            print("  %-30s held" % name)
        else:
            print("  %-30s VIOLATED (seed %s): %s" % (name, v["seed"], v["detail"]))
            print("  %-30s   minimal sequence: %s" % ("", " ; ".join(" ".join(str(x) for x in s)
                                                                    for s in v["sequence"])))
    print("violations: %d of %d invariants" % (len(bad), len(r["invariants"])))
    if a.json:
        print(json.dumps(r))
    return 1 if r["violations"] else 0


if __name__ == "__main__":
    sys.exit(main())
