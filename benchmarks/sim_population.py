"""The default simulated population: calibrated subjects kept inside the 3DC range.

    python benchmarks/sim_population.py [--data ../shared/datasets/3dc] [--candidates 1-60]
        [--size 12] [--real-json FILE] [--write]

Twelve subjects drawn independently from the measured 3DC distribution do not
stay inside twelve people's range: each end of each measure has an even
chance of falling outside, and the realism report has 17 measures. The
default population is therefore the measured distribution truncated to the
people's range, decided on screening sessions of its own: candidate seeds in
order, each run through the realism protocol (`sim_realism.py`: train on one
block, test on the next) in SCREEN_SEED_BASES sessions, none of which the
report uses (it uses sim_realism's seed base 3000), and kept when every
measure of every screening session lies inside the 12 participants' range.
The realism report then scores the kept subjects on fresh sessions.

With --write the result goes to hal_sim/population.py (generated; do not
edit): the kept seeds, every rejected seed with the measure that rejected
it, and the 3DC ranges used. --real-json takes the 3DC side from a
`sim_realism.py --json` output (its last line) instead of recomputing it.
"""

import argparse
import contextlib
import io
import json
import os
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "benchmarks"))

import sim_realism as sr  # noqa: E402
from host.checks import int_span  # noqa: E402

SCREEN_SEED_BASES = (5000, 7000)       # session seeds 2 s + base (train), + 1 (test); the report's is 3000
OUT = os.path.join(ROOT, "hal_sim", "population.py")


def real_ranges(real):
    """{measure: (min, max)} over the participants' values (None: not measurable)."""
    out = {}
    for k in sr.KEYS:
        v = [x for x in real[k] if x is not None]
        out[k] = (min(v), max(v))
    return out


def outside(values, ranges):
    """The first (measure, value, (lo, hi)) of `values` outside `ranges`, or None."""
    for k in sr.KEYS:
        v = values.get(k)
        if v is None or v != v:                       # not measurable (no still pre-state): no verdict
            continue
        lo, hi = ranges[k]
        if not lo - 1e-9 <= v <= hi + 1e-9:
            return k, v, (lo, hi)
    return None


def screen(seed, ranges, tmp, bases=SCREEN_SEED_BASES):
    """(reason or None if candidate `seed` passes every screening session,
    its mean raw accuracy over the sessions run)."""
    acc = []
    for b in bases:
        with contextlib.redirect_stderr(io.StringIO()):
            r = sr.sim_subject(seed, tmp, seed_base=b)
        acc.append(float(r["raw_accuracy"]))
        bad = outside({k: round(float(r[k]), 4) for k in sr.KEYS}, ranges)
        if bad:
            k, v, (lo, hi) = bad
            return "%s %.4g outside %.4g..%.4g (screen %d)" % (k, v, lo, hi, b), sum(acc) / len(acc)
    return None, sum(acc) / len(acc)


def select(candidates, size, ranges, log=sys.stderr):
    """({kept seed: mean screening accuracy}, {rejected seed: reason}) in
    candidate order, up to `size` kept."""
    kept, rejected = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for seed in candidates:
            if len(kept) == size:
                break
            why, acc = screen(seed, ranges, tmp)
            if why is None:
                kept[seed] = round(acc, 4)
            else:
                rejected[seed] = why
            print("candidate %d: %s" % (seed, "kept" if why is None else "rejected, " + why), file=log, flush=True)
    return kept, rejected


def typical(kept):
    """The kept seed of median screening accuracy (the lower of the middle two)."""
    order = sorted(kept, key=lambda s: (kept[s], s))
    return order[(len(order) - 1) // 2]


def module_text(kept, rejected, ranges, participants):
    lines = ['"""The default simulated population, chosen by `python benchmarks/sim_population.py --write`',
             "(generated; do not edit).", "",
             "Calibrated subject seeds kept because every realism measure of each of their",
             "screening sessions (seed bases %s) lies inside the range of 3DC participants %s;" % (
                 ", ".join(str(b) for b in SCREEN_SEED_BASES), participants),
             "REJECTED names what put each other candidate outside. TYPICAL, the subject",
             "of median screening accuracy, is the main job's default subject.", '"""', "",
             "SUBJECTS = %r" % (tuple(kept),),
             "TYPICAL = %d" % typical(kept),
             "SCREEN_ACCURACY = %r" % (kept,),
             "SCREEN_SEED_BASES = %r" % (SCREEN_SEED_BASES,),
             "REJECTED = {"]
    lines += ["    %d: %r," % (s, why) for s, why in sorted(rejected.items())]
    lines += ["}", "RANGES_3DC = {"]
    lines += ["    %r: (%r, %r)," % (k, lo, hi) for k, (lo, hi) in ranges.items()]
    lines += ["}", ""]
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=sr.DEFAULT_DATA, help="3DC folder (default %(default)s)")
    ap.add_argument("--participants", default="1-12", help="3DC participants (default %(default)s)")
    ap.add_argument("--candidates", default="1-60", help="candidate seeds, in order (default %(default)s)")
    ap.add_argument("--size", type=int, default=12, help="subjects to keep (default %(default)s)")
    ap.add_argument("--real-json", help="3DC side from a `sim_realism.py --json` output")
    ap.add_argument("--write", action="store_true", help="write hal_sim/population.py")
    a = ap.parse_args(argv)
    try:
        pids = int_span(a.participants, 1, 99, "--participants")
        cands = int_span(a.candidates, 0, 10 ** 6, "--candidates")
        if a.size < 1:
            raise ValueError
    except ValueError:
        print("sim_population: error: --participants/--candidates like 1-60 or 1,3,5; --size >= 1", file=sys.stderr)
        return 2
    import torch
    torch.set_num_threads(1)
    os.environ.setdefault("PYTHONHASHSEED", "0")
    if a.real_json:
        try:
            with open(a.real_json) as f:
                real = json.loads(f.read().strip().splitlines()[-1])["real"]
        except (OSError, ValueError, KeyError, IndexError) as e:
            print("sim_population: error: %s is not a sim_realism --json output (%s)" % (a.real_json, e),
                  file=sys.stderr)
            return 2
    else:
        if not all(os.path.isfile(os.path.join(a.data, "p%02d_train.npz" % p)) for p in pids):
            print("sim_population: error: no 3DC data at %s" % a.data, file=sys.stderr)
            return 2
        real = {k: [] for k in sr.KEYS}
        with tempfile.TemporaryDirectory() as tmp:
            for p in pids:
                with contextlib.redirect_stderr(io.StringIO()):
                    r = sr.real_subject(a.data, p, tmp)
                for k in sr.KEYS:
                    v = float(r[k])
                    real[k].append(round(v, 4) if v == v else None)
    ranges = real_ranges(real)
    kept, rejected = select(cands, a.size, ranges)
    print("kept %d of %d candidates: %s" % (len(kept), len(kept) + len(rejected), ", ".join(map(str, kept))))
    if kept:
        print("typical (median screening accuracy): %d" % typical(kept))
    by = {}
    for why in rejected.values():
        by[why.split()[0]] = by.get(why.split()[0], 0) + 1
    print("rejected by: " + (", ".join("%s %d" % kv for kv in sorted(by.items(), key=lambda kv: -kv[1])) or "-"))
    if len(kept) < a.size:
        print("sim_population: only %d of %d subjects passed; widen --candidates" % (len(kept), a.size),
              file=sys.stderr)
        return 1
    if a.write:
        with open(OUT, "w") as f:
            f.write(module_text(kept, rejected, ranges, a.participants))
        print("wrote %s" % OUT)
    return 0


if __name__ == "__main__":
    sys.exit(main())
