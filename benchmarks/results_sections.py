"""The sections of docs/results.md: for each, the command it runs (`run(a)` -> data that
JSON can store) and how its table is drawn (`render(data)` -> markdown). Used by
benchmarks/readme_figures.py, which runs them, stores their outputs and writes the document.
"""

import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

DATA = os.path.join(os.path.dirname(ROOT), "shared", "datasets", "3dc")
ENV = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
#: sections tests/test_results_doc.py reruns (seconds each, deterministic figures)
CHEAP = ("sim1", "link", "builds")


class Skipped(Exception):
    """A section's inputs are missing (the message says which)."""


class Failed(Exception):
    """A section's command failed (the message is the end of its stderr)."""


def run(cmd, **kw):
    """Run `cmd` in the repo root -> CompletedProcess (stdout text)."""
    return subprocess.run(cmd, cwd=ROOT, env=ENV, capture_output=True, text=True, **kw)


def checked(cmd, ok=(0,)):
    """stdout of `cmd` (python scripts run with this interpreter); Failed if its exit status is
    not in `ok`. With ok=(0, 1) -> (stdout, status) (status 1: the script says a target is missed)."""
    exe = [sys.executable] + cmd[1:] if cmd[0] == "python" else cmd
    p = run(exe)
    if p.returncode not in ok:
        raise Failed("`%s` exited %d: %s" % (" ".join(cmd), p.returncode, p.stderr.strip()[-300:]))
    return p.stdout if ok == (0,) else (p.stdout, p.returncode)


def last_json(text):
    return json.loads(text.strip().splitlines()[-1])


def micropython():
    return shutil.which("micropython", path=os.path.dirname(sys.executable) + os.pathsep
                        + os.environ.get("PATH", ""))


def table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def text_block(text):
    return "```\n" + text.rstrip() + "\n```"


# --- sections: run(a) -> data (JSON-able), render(data) -> markdown ---

STARTUP_CMDS = ("--help", "record --help", "eval --help", "monitor --help", "convert --help", "fit --help")


def run_startup(a):
    rows = []
    for cmd in STARTUP_CMDS:
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            run([sys.executable, "-m", "trainer.cli"] + cmd.split())
            times.append(time.perf_counter() - t0)
        probe = run([sys.executable, "-c", "import sys; from trainer import cli; "
                     "cli.build_parser(%r); print('torch' in sys.modules)"
                     % (cmd.split()[0] if cmd != "--help" else None)])
        rows.append([cmd, round(statistics.median(times), 2), probe.stdout.strip()])
    return rows


def render_startup(rows):
    return table(("command", "wall (s), median of 5", "torch imported"),
                 [("`trainer %s`" % c, "%.2f" % t, torch) for c, t, torch in rows])


def run_device(a):
    exe = micropython()
    if exe is None:
        raise Skipped("no micropython on PATH")
    runs = []
    for _ in range(a.runs):
        p = run([exe, "benchmarks/device_bench.py"])
        if p.returncode:
            raise Failed("benchmarks/device_bench.py: %s" % p.stderr.strip()[-300:])
        r = last_json(p.stdout)
        runs.append({fs: {impl: {k: v[k] for k in ("features_us", "network_us", "window_us", "alloc_bytes")}
                          for impl, v in r["pipelines"][fs]["impls"].items()}
                     for fs in ("td3", "fd8")})
    return runs


def render_device(runs):
    def span(vals):
        lo, hi = min(vals), max(vals)
        f = "%.1f" if hi < 20 else "%.0f"
        return f % lo if f % lo == f % hi else (f % lo) + "-" + (f % hi)
    rows = []
    for fs, net in (("td3", "9-10-5"), ("fd8", "24-10-5")):
        for impl in ("viper", "python"):
            rs = [r[fs].get(impl) for r in runs]
            if None in rs:
                continue
            rows.append(("%s %s" % (fs, net), impl, span([r["features_us"] for r in rs]),
                         span([r["network_us"] for r in rs]), span([r["window_us"] for r in rs]),
                         "%d bytes" % max(r["alloc_bytes"] for r in rs)))
    return ("unix port on this machine's x86-64, min-max over %d runs (microseconds move with load on a "
            "shared machine):\n\n" % len(runs)
            + table(("pipeline", "kernels", "features (us)", "network (us)", "whole window (us)",
                     "heap per window"), rows))


TD_KEYS = ("accuracy_float", "accuracy_device", "accuracy_lda", "agreement")


def run_3dc(a):
    from host.checks import int_span
    from trainer import compare
    if not os.path.isdir(a.data):
        raise Skipped("no 3DC data at %s" % a.data)
    per = {}
    for p in int_span(a.participants, 1, 12, "--participants"):
        tr, te = (os.path.join(a.data, "p%02d_%s.npz" % (p, k)) for k in ("train", "test"))
        if not (os.path.isfile(tr) and os.path.isfile(te)):
            continue
        res = compare.compare([tr], [te], channels="0,3,7", bench=False)["pipelines"]
        per["p%02d" % p] = {fs: {k: float(res[fs][k]) for k in TD_KEYS + ("epochs", "train_seconds")}
                            for fs in ("td3", "fd8")}
        print("  p%02d done" % p, file=sys.stderr, flush=True)
    if not per:
        raise Skipped("no 3DC participant files in %s" % a.data)
    return per


def render_3dc(per):
    def mean(fs, k):
        return sum(r[fs][k] for r in per.values()) / len(per)
    rows = [(p,) + tuple("%.2f" % (100 * r["td3"][k]) for k in TD_KEYS)
            + ("%d" % r["td3"]["epochs"], "%.1f" % r["td3"]["train_seconds"]) for p, r in per.items()]
    rows.append(("**mean**",) + tuple("**%.2f**" % (100 * mean("td3", k)) for k in TD_KEYS)
                + ("%.0f" % mean("td3", "epochs"), "%.1f" % mean("td3", "train_seconds")))
    within = table(("subject", "float net", "device net", "LDA", "agreement", "epochs", "training (s)"), rows)
    t1 = []
    for label, k, fmt in (("accuracy, float net", "accuracy_float", "%.1f %%"),
                          ("accuracy, device integer net", "accuracy_device", "%.1f %%"),
                          ("accuracy, LDA on the same features", "accuracy_lda", "%.1f %%"),
                          ("training epochs (mean)", "epochs", "%.1f"),
                          ("training time (mean)", "train_seconds", "%.1f s")):
        t1.append((label,) + tuple(fmt % (100 * mean(fs, k) if "accuracy" in k else mean(fs, k))
                                   for fs in ("fd8", "td3")))
    return ("Within subject, td3 (the same fits as `python -m trainer.bench`), per cent of test windows:\n\n"
            + within + "\n\nThe paper's Table 1 on 3DC (`python benchmarks/compare_3dc.py` runs the same "
            "fits), means over %d participants (paper: frequency 95.85 %%, time 97.25 %% float accuracy, "
            "70 / 99 epochs, 1 s / 33 s training):\n\n" % len(per)
            + table(("parameter", "fd8", "td3"), t1))


SIM_KEYS = ("decision_accuracy", "decision_accuracy_all_windows", "median_onset_delay_ms",
            "median_raw_onset_delay_ms", "onsets_missed", "false_movements", "servo_limit_violations",
            "hold_windows")


def run_sim1(a):
    r = last_json(checked(["python", "-m", "hal_sim", "--fast", "--seed", "1", "--json", "--quiet"]))
    d = {k: r[k] for k in SIM_KEYS}
    d["forces_n"] = r["final"]["forces_n"]
    return d


def render_sim1(d):
    return table(("decision accuracy", "over all windows", "median onset delay (ms)", "raw classifier (ms)",
                  "onsets missed", "false movements", "servo limit violations", "hold windows",
                  "final forces (N)"),
                 [("%.1f %%" % (100 * d["decision_accuracy"]), "%.1f %%" % (100 * d["decision_accuracy_all_windows"]),
                   "%g" % d["median_onset_delay_ms"], "%g" % d["median_raw_onset_delay_ms"], d["onsets_missed"],
                   d["false_movements"], d["servo_limit_violations"], d["hold_windows"],
                   " / ".join("%.2f" % v for v in d["forces_n"]))])


def run_soak(a):
    out = []
    for extra in (["--seconds", "1800"], ["--seconds", "600", "--interpreter", "micropython"]):
        if "micropython" in extra and micropython() is None:
            continue
        t0 = time.perf_counter()
        r = last_json(checked(["python", "-m", "hal_sim", "--fast", "--seed", "7"] + extra + ["--json", "--quiet"]))
        out.append({"run": " ".join(extra), "wall_s": round(time.perf_counter() - t0),
                    **{k: r[k] for k in ("windows", "decision_accuracy", "median_onset_delay_ms", "onsets_missed",
                                         "false_movements", "servo_limit_violations", "hold_windows")}})
    return out


def render_soak(rows):
    return table(("run", "windows", "wall (s)", "decision accuracy", "median onset delay (ms)", "onsets missed",
                  "false movements", "servo limit violations", "hold windows"),
                 [("`%s`" % r["run"], r["windows"], r["wall_s"], "%.2f %%" % (100 * r["decision_accuracy"]),
                   "%g" % r["median_onset_delay_ms"], r["onsets_missed"], r["false_movements"],
                   r["servo_limit_violations"], r["hold_windows"]) for r in rows])


def run_defaults(a):
    return [ln for ln in checked(["python", "-m", "trainer.defaults", "--check"]).splitlines()
            if ln.startswith("weights")]


def render_defaults(lines):
    return text_block("\n".join(lines))


def run_link(a):
    text = checked(["python", "benchmarks/link_bandwidth.py"])
    budget, _, codec = text.partition("\ncodec")
    return {"budget": budget.rstrip(), "codec": ("codec" + codec).rstrip() if codec else ""}


def render_link(d):
    return text_block(d["budget"] + ("\n\n" + d["codec"] if d["codec"] else ""))


BUILD_HEAD = re.compile(r"^(\S+) \((.*)\): (\d+) files")
BUILD_TOTAL = re.compile(r"^total (\d+) bytes = ([\d.]+) % of the board's (\d+)-byte filesystem \((.*)\)")


def run_builds(a):
    import tempfile
    from boards import profiles
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for board in profiles.HARDWARE:
            text = checked(["python", "-m", "boards.build", board, "--out", os.path.join(tmp, board)])
            head = [m for m in map(BUILD_HEAD.match, text.splitlines()) if m][0]
            total = [m for m in map(BUILD_TOTAL.match, text.splitlines()) if m][0]
            rows.append({"board": board, "name": head.group(2), "files": int(head.group(3)),
                         "bytes": int(total.group(1)), "flash_bytes": int(total.group(3)),
                         "pct": float(total.group(2)), "how": total.group(4)})
    return rows


def render_builds(rows):
    return table(("board", "files", "bytes", "of the filesystem", "share", "compiled as"),
                 [("`%s` (%s)" % (r["board"], r["name"]), r["files"], "{:,}".format(r["bytes"]),
                   "{:,}".format(r["flash_bytes"]), "%.1f %%" % r["pct"], r["how"]) for r in rows])


def stdout_section(cmd, needs=None, target_exit=False):
    """A section whose output is the human table `cmd` prints (stdout, verbatim). With
    `target_exit` the script exits 1 when one of its targets is missed: the output is kept
    with its status ({"stdout", "exit"})."""
    def go(a):
        if needs:
            why = needs(a)
            if why:
                raise Skipped(why)
        if not target_exit:
            return checked(cmd).rstrip()
        out, status = checked(cmd, ok=(0, 1))
        return {"stdout": out.rstrip(), "exit": status}
    return go


def render_text(d):
    """A stdout section: the text, and the exit status when the script says a target is missed."""
    if isinstance(d, str):
        return text_block(d)
    return text_block(d["stdout"]) + ("\n\nExit status %d: the script says at least one of its targets is "
                                      "missed (its docstring names them)." % d["exit"] if d["exit"] else "")


def _need_3dc(a):
    return None if os.path.isdir(a.data) else "no 3DC data at %s" % a.data


def _need_kit(a):
    kit = os.environ.get("MCU_EMU_DIR") or os.path.join(os.path.dirname(ROOT), "shared", "tools", "mcu-emu")
    return None if os.path.isdir(kit) and shutil.which("qemu-system-arm") else "no mcu-emu kit or qemu-system-arm"


# name: (title, command shown above the table, run, render)
SECTIONS = {
    "startup": ("Start-up time of the trainer commands",
                "python -m trainer.cli CMD --help  (wall time, median of 5)", run_startup, render_startup),
    "device": ("Device pipeline per window (unix MicroPython, x86-64)",
               "micropython benchmarks/device_bench.py  (5 runs)", run_device, render_device),
    "mcu": ("Device code on emulated Cortex-M0/M3 (k instructions per window, heap)",
            "python benchmarks/mcu_bench.py", stdout_section(["python", "benchmarks/mcu_bench.py"], _need_kit),
            render_text),
    "profile": ("App step profile on the emulated Cortex-M0 (k instructions per call)",
                "python benchmarks/mcu_app_profile.py --target armv6m",
                stdout_section(["python", "benchmarks/mcu_app_profile.py", "--target", "armv6m"], _need_kit),
                render_text),
    "3dc": ("3DC within subject and the paper's Table 1",
            "trainer compare pNN_train.npz --test pNN_test.npz --channels 0,3,7 --no-bench, participants 1-12",
            run_3dc, render_3dc),
    "online": ("Online replay on 3DC: what the user feels",
               "python benchmarks/online_replay.py",
               stdout_section(["python", "benchmarks/online_replay.py"], _need_3dc), render_text),
    "refit": ("Re-fit after re-donning (3DC, armband turned by one electrode)",
              "python benchmarks/refit.py", stdout_section(["python", "benchmarks/refit.py"], _need_3dc), render_text),
    "sim1": ("Simulator: the default session",
             "python -m hal_sim --fast --seed 1 --json", run_sim1, render_sim1),
    "sim": ("Simulator over seeds",
            "python benchmarks/sim_bench.py --seeds 1-5",
            stdout_section(["python", "benchmarks/sim_bench.py", "--seeds", "1-5"]), render_text),
    "soak": ("Simulator soak",
             "python -m hal_sim --fast --seed 7 --seconds 1800 (and --seconds 600 --interpreter micropython) --json",
             run_soak, render_soak),
    "defaults": ("Default weights regenerated",
                 "python -m trainer.defaults --check", run_defaults, render_defaults),
    "control": ("Decision smoothing defaults on 3DC",
                "python benchmarks/control_tuning.py --participants 2-9",
                stdout_section(["python", "benchmarks/control_tuning.py", "--participants", "2-9"], _need_3dc),
                render_text),
    "signal": ("Electrode faults and signal changes",
               "python benchmarks/signal_faults.py",
               stdout_section(["python", "benchmarks/signal_faults.py"], target_exit=True), render_text),
    "wear": ("Flash wear of the posture record",
             "python benchmarks/posture_wear.py",
             stdout_section(["python", "benchmarks/posture_wear.py"]), render_text),
    "faults": ("Resets, stalls, link faults in hal_sim",
               "python benchmarks/faults.py", stdout_section(["python", "benchmarks/faults.py"], target_exit=True),
               render_text),
    "builds": ("Board builds with the shipped weights",
               "python -m boards.build BOARD  (every board of boards/profiles.py)", run_builds, render_builds),
    "link": ("Serial link budget and codec",
             "python benchmarks/link_bandwidth.py", run_link, render_link),
}

#: figures docs/results.md does not carry, and the script that reproduces each
NOT_HERE = (
    ("the simulated subjects against 3DC (realism, ~20 min)", "python benchmarks/sim_realism.py --json"),
    ("everyday changes on the simulated test block", "python benchmarks/sim_realism.py --skip-real --sessions 1 "
                                                     "--jobs 1 --changes"),
    ("the default population's choice", "python benchmarks/sim_population.py"),
    ("front-end gain per subject", "python benchmarks/gain_fitting.py"),
    ("model choice on training data only", "python benchmarks/model_cv.py --participants 1-12"),
    ("where one App step spends its instructions, heap locked", "python benchmarks/mcu_app_profile.py --heap-locked"),
    ("the long safety fuzzer run", "python benchmarks/safety_fuzz.py"),
    ("gate and smoother cost", "micropython benchmarks/control_bench.py"),
    ("the quickstart's steps timed", "python benchmarks/deploy_journey.py"),
)
