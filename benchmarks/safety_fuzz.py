"""Stateful safety fuzzer, the long run (`hal_sim.fuzz`): hypothesis searches
sequences of classifier outputs, link commands, malformed frames, HIL
sessions, resets, power cuts (also mid store write), a full flash, stalls and
driver exceptions for a violation of each safety invariant, and shrinks each
one it finds to a minimal sequence.

    python benchmarks/safety_fuzz.py --steps N [--seed S] [--json]

`--steps`: rules to run in all (shared between the invariants; shrinking
included); `--seed`: a search seed (default: derandomized, the same search
every time). Prints one line per invariant; with --json the last line is
{"steps": int, "sequences": int, "invariants": [str, ...],
 "violations": [{"invariant": str, "sequence": [...], "detail": str}]}.
Exits 1 when any invariant was violated, 2 on a command-line mistake.
"""

import json
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)


def main(argv=None):
    from host.checks import Parser, UsageError
    ap = Parser(prog="python benchmarks/safety_fuzz.py", description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=2000, help="rules to run in all (default 2000)")
    ap.add_argument("--seed", type=int, default=None, help="search seed (default: derandomized)")
    ap.add_argument("--json", action="store_true", help="last stdout line: one JSON object")
    try:
        a = ap.parse_args(argv)
        if a.steps < 1:
            raise UsageError("--steps must be at least 1, got %d" % a.steps)
    except UsageError as e:             # a command-line mistake: one line, exit 2
        ap.exit(2, "%s: %s\n" % (ap.prog, e))
    from hal_sim import fuzz
    t0 = time.time()
    r = fuzz.run(steps=a.steps, seed=a.seed)
    bad = {v["invariant"]: v for v in r["violations"]}
    print("safety fuzz: %d rules, %d sequences, seed %s, %.0f s"
          % (r["steps"], r["sequences"], "derandomized" if a.seed is None else a.seed, time.time() - t0))
    for name in r["invariants"]:
        v = bad.get(name)
        if v is None:
            print("  %-30s held" % name)
        else:
            print("  %-30s VIOLATED: %s" % (name, v["detail"]))
            print("  %-30s   minimal sequence: %s" % ("", " ; ".join(" ".join(str(x) for x in s)
                                                                    for s in v["sequence"])))
    print("violations: %d of %d invariants" % (len(bad), len(r["invariants"])))
    if a.json:
        print(json.dumps(r))
    return 1 if r["violations"] else 0


if __name__ == "__main__":
    sys.exit(main())
