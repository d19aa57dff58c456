"""Rerun every figure docs/reference.md quotes and print ready tables, so
drift is visible (diff the output against docs/reference.md).

    python benchmarks/readme_figures.py                       # all sections
    python benchmarks/readme_figures.py --only startup,sim    # a subset
    python benchmarks/readme_figures.py --skip 3dc,soak       # all but the slow ones
    python benchmarks/readme_figures.py --list

Sections (docs/reference.md section in brackets; the command each figure comes from is
printed above its table):
  startup   [Trainer]          wall time of `trainer --help`, `record/eval/monitor --help` (median of 5)
  device    [Device core]      `micropython benchmarks/device_bench.py`, --runs times (min-max over runs)
  3dc       [Trainer, Table 1] `trainer compare` on every 3DC participant, ONE set of fits:
                               the td3 rows give the within-subject bench table (the same fits as
                               `python -m trainer.bench`), td3+fd8 the paper's Table 1
                               (`benchmarks/compare_3dc.py`); slow (24 fits, ~3-5 min on 2 cores)
  sim       [Simulator]        `python -m hal_sim --fast --seed 1 --json`, `benchmarks/sim_bench.py --seeds 1-5`
  soak      [Simulator]        `python -m hal_sim --fast --seed 7 --seconds 1800` (+ 600 s under micropython); slow
  defaults  [Default weights]  `python -m trainer.defaults --check` (regenerates in a temp folder)
  control   [Control]          `benchmarks/control_tuning.py --participants 2-9` and `--source sim`; slow
  link      [Serial link]      `benchmarks/link_bandwidth.py`
Skips a section whose inputs are missing (3DC data, micropython) with a note.
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from host.checks import EXIT_INTERRUPTED, EXIT_USAGE, Parser, UsageError  # noqa: E402

DATA = os.path.join(os.path.dirname(ROOT), "shared", "datasets", "3dc")
ENV = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))


def say(text=""):
    print(text, flush=True)


def heading(name, cmd):
    say()
    say("## %s" % name)
    say("`%s`" % cmd)
    say()


def run(cmd, **kw):
    """Run `cmd` in the repo root -> CompletedProcess (stdout text)."""
    return subprocess.run(cmd, cwd=ROOT, env=ENV, capture_output=True, text=True, **kw)


def micropython():
    return shutil.which("micropython", path=os.path.dirname(sys.executable) + os.pathsep
                        + os.environ.get("PATH", ""))


# --- sections ---

def startup(a):
    heading("startup", "python -m trainer.cli CMD --help  (wall time, median of 5)")
    say("| command | wall (s) | torch imported |")
    say("|---|---|---|")
    for cmd in ("--help", "record --help", "eval --help", "monitor --help", "convert --help",
                "fit --help"):
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            run([sys.executable, "-m", "trainer.cli"] + cmd.split())
            times.append(time.perf_counter() - t0)
        probe = run([sys.executable, "-c", "import sys; from trainer import cli; "
                     "cli.build_parser(%r); print('torch' in sys.modules)"
                     % (cmd.split()[0] if cmd != "--help" else None)])
        say("| `trainer %s` | %.2f | %s |" % (cmd, statistics.median(times), probe.stdout.strip()))


def device(a):
    exe = micropython()
    heading("device", "micropython benchmarks/device_bench.py  (x%d runs)" % a.runs)
    if exe is None:
        say("skipped: no micropython on PATH")
        return
    runs = []
    for _ in range(a.runs):
        p = run([exe, "benchmarks/device_bench.py"])
        if p.returncode:
            say("benchmarks/device_bench.py failed: %s" % p.stderr.strip()[-300:])
            return
        runs.append(json.loads(p.stdout.strip().splitlines()[-1]))
    say("| pipeline | kernels | features (us) | network (us) | whole window (us) | heap per window |")
    say("|---|---|---|---|---|---|")

    def span(vals):
        lo, hi = min(vals), max(vals)
        f = "%.1f" if hi < 20 else "%.0f"
        return f % lo if f % lo == f % hi else (f % lo) + "-" + (f % hi)
    for fs, net in (("td3", "9-10-5"), ("fd8", "24-10-5")):
        for impl in ("viper", "python"):
            rows = [r["pipelines"][fs]["impls"].get(impl) for r in runs]
            if None in rows:
                continue
            say("| %s %s | %s | %s | %s | %s | %d bytes |" % (
                fs, net, impl, span([r["features_us"] for r in rows]),
                span([r["network_us"] for r in rows]), span([r["window_us"] for r in rows]),
                max(r["alloc_bytes"] for r in rows)))


def three_dc(a):
    import numpy as np
    from trainer import compare
    heading("3dc", "trainer compare pNN_train.npz --test pNN_test.npz --channels 0,3,7 --no-bench, "
                   "participants %s" % a.participants)
    if not os.path.isdir(a.data):
        say("skipped: no 3DC data at %s" % a.data)
        return
    from host.checks import int_span
    parts = int_span(a.participants, 1, 12, "--participants")
    per = {}
    for p in parts:
        tr, te = (os.path.join(a.data, "p%02d_%s.npz" % (p, k)) for k in ("train", "test"))
        if not (os.path.isfile(tr) and os.path.isfile(te)):
            say("p%02d: files missing, skipped" % p)
            continue
        per[p] = compare.compare([tr], [te], channels="0,3,7", bench=False)["pipelines"]
        print("  p%02d done" % p, file=sys.stderr, flush=True)
    if not per:
        return
    say("Within subject, td3 (= `python -m trainer.bench`):")
    say()
    say("| subject | float net | device net | LDA | agreement | epochs | training (s) |")
    say("|---|---|---|---|---|---|---|")
    keys = ("accuracy_float", "accuracy_device", "accuracy_lda", "agreement")
    for p, r in per.items():
        t = r["td3"]
        say("| p%02d | %s | %d | %.1f |" % (p, " | ".join("%.2f" % (100 * t[k]) for k in keys),
                                            t["epochs"], t["train_seconds"]))
    say("| **mean** | %s | %.0f | %.1f |" % (
        " | ".join("**%.2f**" % (100 * np.mean([r["td3"][k] for r in per.values()])) for k in keys),
        np.mean([r["td3"]["epochs"] for r in per.values()]),
        np.mean([r["td3"]["train_seconds"] for r in per.values()])))
    say()
    say("Table 1 (= `python benchmarks/compare_3dc.py`), means over %d participants:" % len(per))
    say()
    say("| parameter | fd8 (here) | td3 (here) |")
    say("|---|---|---|")
    for label, k, fmt in (("accuracy, float net", "accuracy_float", "%.1f %%"),
                          ("accuracy, device integer net", "accuracy_device", "%.1f %%"),
                          ("accuracy, LDA on the same features", "accuracy_lda", "%.1f %%"),
                          ("training epochs (mean)", "epochs", "%.1f"),
                          ("training time (mean)", "train_seconds", "%.1f s")):
        vals = []
        for fs in ("fd8", "td3"):
            v = np.mean([r[fs][k] for r in per.values()])
            vals.append(fmt % (100 * v if "accuracy" in k else v))
        say("| %s | %s | %s |" % (label, vals[0], vals[1]))


def sim(a):
    heading("sim", "python -m hal_sim --fast --seed 1 --json")
    p = run([sys.executable, "-m", "hal_sim", "--fast", "--seed", "1", "--json", "--quiet"])
    if p.returncode:
        say("failed: %s" % p.stderr.strip()[-300:])
        return
    r = json.loads(p.stdout.strip().splitlines()[-1])
    f = r["final"]
    say("decision accuracy %.1f %% (%.1f %% over all windows), median onset delay %g ms (raw classifier "
        "%g ms), %d onsets missed, %d servo limit violations; final forces %s N, vibration %s"
        % (100 * r["decision_accuracy"], 100 * r["decision_accuracy_all_windows"],
           r["median_onset_delay_ms"], r["median_raw_onset_delay_ms"], r["onsets_missed"],
           r["servo_limit_violations"], " / ".join("%.2f" % v for v in f["forces_n"]),
           " / ".join("%.2f" % v for v in f["vibration"])))
    heading("sim over seeds", "python benchmarks/sim_bench.py --seeds 1-5")
    p = run([sys.executable, "benchmarks/sim_bench.py", "--seeds", "1-5"])
    say(p.stdout.rstrip() if p.returncode == 0 else "failed: %s" % p.stderr.strip()[-300:])


def soak(a):
    for extra in (["--seconds", "1800"], ["--seconds", "600", "--interpreter", "micropython"]):
        cmd = ["python", "-m", "hal_sim", "--fast", "--seed", "7"] + extra + ["--json", "--quiet"]
        heading("soak", " ".join(cmd))
        if "micropython" in extra and micropython() is None:
            say("skipped: no micropython on PATH")
            continue
        t0 = time.perf_counter()
        p = run([sys.executable] + cmd[1:])
        if p.returncode:
            say("failed: %s" % p.stderr.strip()[-300:])
            continue
        r = json.loads(p.stdout.strip().splitlines()[-1])
        say("%d windows, %.0f s wall: decision accuracy %.2f %%, median onset delay %g ms, "
            "%d servo limit violations, %d hold windows"
            % (r["windows"], time.perf_counter() - t0, 100 * r["decision_accuracy"],
               r["median_onset_delay_ms"], r["servo_limit_violations"], r["hold_windows"]))


def defaults(a):
    heading("defaults", "python -m trainer.defaults --check")
    p = run([sys.executable, "-m", "trainer.defaults", "--check"])
    say("\n".join(ln for ln in p.stdout.splitlines() if ln.startswith("weights")) or
        "failed: %s" % p.stderr.strip()[-300:])


def control(a):
    for extra in (["--participants", "2-9"], ["--source", "sim"]):
        heading("control", "python benchmarks/control_tuning.py " + " ".join(extra))
        p = run([sys.executable, "benchmarks/control_tuning.py"] + extra)
        say(p.stdout.rstrip() if p.returncode == 0 else "failed: %s" % p.stderr.strip()[-300:])


def link(a):
    heading("link", "python benchmarks/link_bandwidth.py")
    p = run([sys.executable, "benchmarks/link_bandwidth.py"])
    say(p.stdout.rstrip() if p.returncode == 0 else "failed: %s" % p.stderr.strip()[-300:])


SECTIONS = {"startup": startup, "device": device, "3dc": three_dc, "sim": sim, "soak": soak,
            "defaults": defaults, "control": control, "link": link}


def _names(text, option):
    names = [t.strip() for t in text.split(",") if t.strip()]
    bad = [n for n in names if n not in SECTIONS]
    if bad or not names:
        raise UsageError("%s %r: unknown section %r (known: %s)"
                         % (option, text, bad[0] if bad else "", ", ".join(SECTIONS)))
    return names


def main(argv=None):
    ap = Parser(prog="benchmarks/readme_figures.py", description=__doc__,
                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", default=None, help="comma-separated sections to run")
    ap.add_argument("--skip", default=None, help="comma-separated sections to leave out")
    ap.add_argument("--list", action="store_true", help="list the sections and exit")
    ap.add_argument("--runs", type=int, default=5, help="device: runs of benchmarks/device_bench.py (default 5)")
    ap.add_argument("--participants", default="1-12", help="3dc: participants (default 1-12)")
    ap.add_argument("--data", default=DATA, help="3dc: folder of pNN_{train,test}.npz")
    try:
        a = ap.parse_args(argv)
        names = _names(a.only, "--only") if a.only else list(SECTIONS)
        if a.skip:
            skip = _names(a.skip, "--skip")
            names = [n for n in names if n not in skip]
        if a.runs < 1:
            raise UsageError("--runs must be >= 1, got %d" % a.runs)
        from host.checks import int_span
        int_span(a.participants, 1, 12, "--participants")
    except UsageError as e:
        print("benchmarks/readme_figures.py: error: %s" % e, file=sys.stderr)
        return EXIT_USAGE
    if a.list:
        for n in SECTIONS:
            print(n)
        return 0
    try:
        for n in names:
            t0 = time.perf_counter()
            SECTIONS[n](a)
            print("  (%s: %.0f s)" % (n, time.perf_counter() - t0), file=sys.stderr, flush=True)
    except KeyboardInterrupt:
        print("benchmarks/readme_figures.py: interrupted (Ctrl-C)", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0


if __name__ == "__main__":
    sys.exit(main())
