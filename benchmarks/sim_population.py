"""The default simulated population: calibrated subjects kept inside the 3DC range.

    python benchmarks/sim_population.py [--data ../shared/datasets/3dc] [--candidates 1-100]
        [--size 12] [--real-json FILE] [--cache FILE] [--jobs 2] [--write]

Twelve subjects drawn independently from the measured 3DC distribution do not
stay inside twelve people's range: each end of each measure has about an even
chance of falling outside, the realism report has 17 measures, and a
subject's measure also varies from one session to the next. The default
population is therefore the measured distribution truncated to the people's
range, decided on screening sessions of its own: every candidate seed runs
the realism protocol (`sim_realism.py`: train on one block, test on the next)
in the SCREEN_SEED_BASES sessions, none of which the report uses (it uses
sim_realism's seed base 3000). From the spread between a candidate's
screening sessions, pooled over all candidates, comes each measure's session
sd; a candidate is kept when the mean of its screening sessions lies inside
the 12 participants' range shrunk by MARGIN_SD session sds at each end (at
most a quarter of the range; not at a floor of 0, rest onsets), so that a fresh session of it most likely
lands inside too. The first `--size` kept seeds in candidate order are the
population; the realism report then scores them on fresh sessions.

With --write the result goes to hal_sim/population.py (generated; do not
edit): the kept seeds, every rejected seed with the measure that rejected
it, the 3DC ranges, session sds and margins used. --real-json takes the 3DC
side from a `sim_realism.py --json` output (its last line) instead of
recomputing it; --cache keeps the screening sessions in a JSON file (reused
while the subject model files are unchanged); --jobs runs candidates in
parallel processes.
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
MARGIN_SD = 1.0                         # range shrunk by this many session sds at each end
MODEL_FILES = ("hal_sim/subjects.py", "hal_sim/emg.py", "hal_sim/calibration.py", "hal_sim/recordings.py",
               "hal_sim/changes.py", "benchmarks/sim_realism.py", "benchmarks/emg_stats.py")
OUT = os.path.join(ROOT, "hal_sim", "population.py")


def real_ranges(real):
    """{measure: (min, max)} over the participants' values (None: not measurable)."""
    out = {}
    for k in sr.KEYS:
        v = [x for x in real[k] if x is not None]
        out[k] = (min(v), max(v))
    return out


def outside(values, ranges, margin=None):
    """The first (measure, value, (lo, hi)) of `values` outside `ranges`
    (each shrunk by margin[measure] at both ends), or None."""
    for k in sr.KEYS:
        v = values.get(k)
        if v is None or v != v:                       # not measurable (no still pre-state): no verdict
            continue
        lo, hi = ranges[k]
        m = margin[k] if margin else 0.0
        lo_m = lo + m if lo != 0.0 else lo                # 0 is the floor of a count (rest onsets)
        if not lo_m - 1e-9 <= v <= hi - m + 1e-9:
            return k, v, (lo_m, hi - m)
    return None


def session_values(seed, base, tmp):
    """{measure: value} of candidate `seed` in the realism protocol's sessions
    from seed base `base` (None: not measurable)."""
    with contextlib.redirect_stderr(io.StringIO()):
        r = sr.sim_subject(seed, tmp, seed_base=base)
    out = {}
    for k in sr.KEYS:
        v = float(r[k])
        out[k] = round(v, 4) if v == v else None
    return out


def _evaluate(seed):
    with tempfile.TemporaryDirectory() as tmp:
        return seed, {str(b): session_values(seed, b, tmp) for b in SCREEN_SEED_BASES}


def model_fingerprint():
    """Hash of the files that define a subject (a cache from other files is ignored)."""
    import hashlib
    h = hashlib.sha256()
    for f in MODEL_FILES:
        with open(os.path.join(ROOT, f), "rb") as fh:
            h.update(fh.read())
    return h.hexdigest()[:16]


def evaluate_all(candidates, cache_path=None, jobs=1, log=sys.stderr):
    """{seed: {base: {measure: value}}} of every candidate's screening
    sessions (from `cache_path` where it holds them for this subject model)."""
    cache = {}
    fp = model_fingerprint()
    if cache_path and os.path.isfile(cache_path):
        with open(cache_path) as f:
            c = json.load(f)
        if c.get("model") == fp:
            cache = {int(k): v for k, v in c["sessions"].items()}
    todo = [s for s in candidates if s not in cache]
    if todo:
        if jobs > 1:
            import multiprocessing
            with multiprocessing.get_context("spawn").Pool(jobs, initializer=_one_thread) as pool:
                it = pool.imap_unordered(_evaluate, todo)
                for seed, v in it:
                    cache[seed] = v
                    print("candidate %d screened" % seed, file=log, flush=True)
        else:
            for seed in todo:
                cache[seed] = _evaluate(seed)[1]
                print("candidate %d screened" % seed, file=log, flush=True)
        if cache_path:
            with open(cache_path, "w") as f:
                json.dump({"model": fp, "sessions": {str(k): v for k, v in sorted(cache.items())}}, f)
    return {s: cache[s] for s in candidates}


def _one_thread():
    import torch
    torch.set_num_threads(1)


def session_sd(sessions):
    """{measure: sd of one session's value around the subject's own}, pooled
    over candidates from the spread between their screening sessions."""
    sd = {}
    for k in sr.KEYS:
        ss, n = 0.0, 0
        for per in sessions.values():
            v = [x[k] for x in per.values() if x.get(k) is not None]
            if len(v) >= 2:
                mu = sum(v) / len(v)
                ss += sum((x - mu) ** 2 for x in v)
                n += len(v) - 1
        sd[k] = (ss / n) ** 0.5 if n else 0.0
    return sd


def mean_values(per):
    """{measure: mean over the sessions measured (None if none)}."""
    out = {}
    for k in sr.KEYS:
        v = [x[k] for x in per.values() if x.get(k) is not None]
        out[k] = sum(v) / len(v) if v else None
    return out


def select(sessions, size, ranges, margin):
    """({kept seed: mean screening accuracy}, {rejected seed: reason}) in
    candidate order, up to `size` kept: a candidate is kept when the mean of
    its screening sessions lies inside every range shrunk by `margin`."""
    kept, rejected = {}, {}
    for seed, per in sessions.items():
        if len(kept) == size:
            break
        mv = mean_values(per)
        bad = outside(mv, ranges, margin)
        if bad is None:
            kept[seed] = round(mv["raw_accuracy"], 4)
        else:
            k, v, (lo, hi) = bad
            rejected[seed] = "%s %.4g outside %.4g..%.4g" % (k, v, lo, hi)
    return kept, rejected


def margins(ranges, sd):
    """{measure: MARGIN_SD x its session sd, at most a quarter of the range}."""
    return {k: min(MARGIN_SD * sd[k], 0.25 * (ranges[k][1] - ranges[k][0])) for k in sr.KEYS}


def typical(kept):
    """The kept seed of median screening accuracy (the lower of the middle two)."""
    order = sorted(kept, key=lambda s: (kept[s], s))
    return order[(len(order) - 1) // 2]


def module_text(kept, rejected, ranges, sd, margin, participants, n_candidates):
    lines = ['"""The default simulated population, chosen by `python benchmarks/sim_population.py --write`',
             "(generated; do not edit).", "",
             "Calibrated subject seeds kept because the mean of their screening sessions (seed",
             "bases %s) lies inside the range of 3DC participants %s, shrunk at each end by" % (
                 ", ".join(str(b) for b in SCREEN_SEED_BASES), participants),
             "MARGIN (%.1f session sds, SESSION_SD, pooled over %d candidates; at most a quarter" % (
                 MARGIN_SD, n_candidates),
             "of the range). REJECTED names what put each other candidate outside. TYPICAL,",
             "the subject of median screening accuracy, is the main job's default subject.", '"""', "",
             "SUBJECTS = %r" % (tuple(kept),),
             "TYPICAL = %d" % typical(kept),
             "SCREEN_ACCURACY = %r" % (kept,),
             "SCREEN_SEED_BASES = %r" % (SCREEN_SEED_BASES,),
             "REJECTED = {"]
    lines += ["    %d: %r," % (s, why) for s, why in sorted(rejected.items())]
    lines += ["}", "RANGES_3DC = {"]
    lines += ["    %r: (%r, %r)," % (k, lo, hi) for k, (lo, hi) in ranges.items()]
    lines += ["}", "SESSION_SD = {"]
    lines += ["    %r: %r," % (k, round(v, 5)) for k, v in sd.items()]
    lines += ["}", "MARGIN = {"]
    lines += ["    %r: %r," % (k, round(v, 5)) for k, v in margin.items()]
    lines += ["}", ""]
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=sr.DEFAULT_DATA, help="3DC folder (default %(default)s)")
    ap.add_argument("--participants", default="1-12", help="3DC participants (default %(default)s)")
    ap.add_argument("--candidates", default="1-100", help="candidate seeds, in order (default %(default)s)")
    ap.add_argument("--size", type=int, default=12, help="subjects to keep (default %(default)s)")
    ap.add_argument("--real-json", help="3DC side from a `sim_realism.py --json` output")
    ap.add_argument("--cache", help="JSON file keeping the screening sessions")
    ap.add_argument("--jobs", type=int, default=1, help="parallel processes (default %(default)s)")
    ap.add_argument("--write", action="store_true", help="write hal_sim/population.py")
    a = ap.parse_args(argv)
    try:
        pids = int_span(a.participants, 1, 99, "--participants")
        cands = int_span(a.candidates, 0, 10 ** 6, "--candidates")
        if a.size < 1 or a.jobs < 1:
            raise ValueError
    except ValueError:
        print("sim_population: error: --participants/--candidates like 1-100 or 1,3,5; --size, --jobs >= 1",
              file=sys.stderr)
        return 2
    if a.real_json:
        try:
            with open(a.real_json) as f:
                real = json.loads(f.read().strip().splitlines()[-1])["real"]
            [real[k] for k in sr.KEYS]
        except (OSError, ValueError, KeyError, IndexError, TypeError) as e:
            print("sim_population: error: %s is not a sim_realism --json output (%s)" % (a.real_json, e),
                  file=sys.stderr)
            return 2
    else:
        if not all(os.path.isfile(os.path.join(a.data, "p%02d_train.npz" % p)) for p in pids):
            print("sim_population: error: no 3DC data at %s" % a.data, file=sys.stderr)
            return 2
    _one_thread()
    os.environ.setdefault("PYTHONHASHSEED", "0")
    if not a.real_json:
        real = {k: [] for k in sr.KEYS}
        with tempfile.TemporaryDirectory() as tmp:
            for p in pids:
                with contextlib.redirect_stderr(io.StringIO()):
                    r = sr.real_subject(a.data, p, tmp)
                for k in sr.KEYS:
                    v = float(r[k])
                    real[k].append(round(v, 4) if v == v else None)
    ranges = real_ranges(real)
    sessions = evaluate_all(cands, a.cache, a.jobs)
    sd = session_sd(sessions)
    margin = margins(ranges, sd)
    kept, rejected = select(sessions, a.size, ranges, margin)
    print("session sd / margin: " + ", ".join("%s %.3g/%.3g" % (k, sd[k], margin[k]) for k in sr.KEYS))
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
            f.write(module_text(kept, rejected, ranges, sd, margin, a.participants, len(sessions)))
        print("wrote %s" % OUT)
    return 0


if __name__ == "__main__":
    sys.exit(main())
