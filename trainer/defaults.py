"""Regenerate the shipped default weights from simulated recordings:

    python -m trainer.defaults            # writes device/trained/weights.py, weights_fd.py and weights_1k.py
    python -m trainer.defaults --check    # regenerate in a temp folder, compare with the committed ones

Equivalent to
    python -m hal_sim.fitting --subject 18       # DEFAULT_SUBJECT's front-end gain G, set at fitting (500)
    python -m hal_sim.recordings --out build/simrec --subject-seed 18 --train-sessions 4 --test-sessions 1 --reps 4 --direct 2 --gain G
    trainer fit build/simrec/train --test build/simrec/test --out device/trained/weights.py
    trainer fit build/simrec/train --test build/simrec/test --features fd8 --out device/trained/weights_fd.py
    python -m hal_sim.recordings --out build/simrec/fs1000 ... --gain G --fs 1000
    trainer fit build/simrec/fs1000/train --test build/simrec/fs1000/test --out device/trained/weights_1k.py

weights.py and weights_fd.py are for 2000 Hz boards (the Pico, the
simulator's default); weights_1k.py for the 1000 Hz boards (ESP32, ESP32-C3,
CircuitPython), whose builds install it as device/trained/weights.py
(`boards.profiles`, `python -m boards.build BOARD`).

Reproducible on one machine (fixed seeds, one thread, float64: the same tree
writes the same bytes there), not across CPUs: torch's and numpy's float
kernels round differently on other x86 CPUs (SIMD width, fused multiply-add),
and L-BFGS amplifies that, so another machine may write other bytes (seen:
fd8 97.45 % there vs 97.33 % here). `--check` says what holds: it regenerates
into a temporary folder, scores the committed modules and the regenerated ones
with the device kernel on the regenerated test session, and passes (exit 0)
when each pair is within TOLERANCE_PP percentage points; it also reports
whether the bytes are identical.
"""

import argparse
import os
import sys
import tempfile
from pathlib import Path

from hal_sim import fitting, recordings
from hal_sim.subjects import DEFAULT_SUBJECT
from trainer import evaluate, fit

ROOT = Path(__file__).resolve().parent.parent
# (feature set, module, sample rate in Hz): one default per board rate (boards.profiles)
TARGETS = (("td3", "weights.py", 2000), ("fd8", "weights_fd.py", 2000), ("td3", "weights_1k.py", 1000))
BASE_FS_HZ = 2000       # the rate of the recordings in `rec_dir` itself; others go to rec_dir/fsN
TOLERANCE_PP = 1.0      # --check: committed vs regenerated test accuracy, percentage points
REC_ARGS = ["--subject-seed", str(DEFAULT_SUBJECT), "--train-sessions", "4", "--test-sessions", "1", "--reps", "4",
            "--direct", "2"]


def regenerate(rec_dir, out_dir, quiet=False):
    """Fit the default subject's front-end gain (`hal_sim.fitting`), simulate
    the recordings at it into `rec_dir`, fit both modules into `out_dir` (their
    GAIN is the recordings'); returns {name: fit result}."""
    gain = fitting.fitted_gain(DEFAULT_SUBJECT)
    if not quiet:
        print("subject %d: %s" % (DEFAULT_SUBJECT, gain.describe()))
    for fs in sorted({t[2] for t in TARGETS}):
        clear_recordings(rec_folder(rec_dir, fs))
        recordings.main(["--out", str(rec_folder(rec_dir, fs))] + REC_ARGS
                        + ["--gain", str(gain.gain), "--fs", str(fs)])
    res = {}
    for feature_set, name, fs in TARGETS:
        rec = rec_folder(rec_dir, fs)
        # the paper's network (9-10-5 / 24-10-5) with the per-user control calibration
        # (`trainer.calibrate`, on by default in `trainer fit`), so the shipped modules are
        # made the way a user's own are: on hal_sim's default script it starts about a fifth
        # of hand_config's false movements, for lower settled accuracy and later onsets
        # (README, "Default weights")
        r = fit.run_fit([str(rec / "train")], [str(rec / "test")], out=str(Path(out_dir) / name),
                        feature_set=feature_set, model_kind="net", calibrate=True)
        res[name] = r
        if not quiet:
            print("%s: %s, test accuracy device %.2f%% (float %.2f%%, LDA %.2f%%), checksum %s"
                  % (name, feature_set, 100 * r["test_accuracy_device"], 100 * r["test_accuracy_float"],
                     100 * r["test_accuracy_lda"], r["checksum"]))
    return res


def rec_folder(rec_dir, fs):
    """Where the simulated recordings at `fs` Hz go."""
    return Path(rec_dir) if fs == BASE_FS_HZ else Path(rec_dir) / ("fs%d" % fs)


def clear_recordings(rec):
    """Remove the simulated recordings (sim_*.npz) an earlier run left in
    `rec`/train and `rec`/test: `trainer fit` trains on every recording in
    the folder, so another subject's sessions would join the training set."""
    for sub in ("train", "test"):
        for p in sorted((Path(rec) / sub).glob("sim_*.npz")):
            p.unlink()


def check(committed_dir, tolerance=TOLERANCE_PP):
    """Regenerate in a temp folder and compare with the modules in
    `committed_dir`; returns (ok, lines)."""
    lines, ok = [], True
    with tempfile.TemporaryDirectory() as tmp:
        res = regenerate(os.path.join(tmp, "simrec"), tmp, quiet=True)
        for feature_set, name, fs in TARGETS:
            test = str(rec_folder(os.path.join(tmp, "simrec"), fs) / "test")
            mine = Path(committed_dir) / name
            new = Path(tmp) / name
            a = evaluate.run_eval(str(mine), [test])["test_accuracy_device"]
            b = res[name]["test_accuracy_device"]
            same = mine.read_bytes() == new.read_bytes()
            good = abs(a - b) * 100 <= tolerance
            ok &= good
            lines.append("%s (%s): committed %.2f%%, regenerated %.2f%% on the regenerated test "
                         "session: %+.2f points (tolerance %.2f) %s; bytes %s"
                         % (name, feature_set, 100 * a, 100 * b, 100 * (b - a), tolerance,
                            "ok" if good else "FAIL", "identical" if same else "differ"))
    return ok, lines


def main(argv=None):
    from host.checks import Parser, UsageError, at_least

    ap = Parser(prog="python -m trainer.defaults", description=__doc__,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--recordings", default=str(ROOT / "build" / "simrec"), help="where the simulated recordings go (its earlier sim_*.npz are removed first)")
    ap.add_argument("--out-dir", default=str(ROOT / "device" / "trained"), help="where the weights modules go")
    ap.add_argument("--check", action="store_true",
                    help="regenerate in a temp folder and compare with the modules in --out-dir (exit 1 if off)")
    ap.add_argument("--tolerance", type=float, default=TOLERANCE_PP,
                    help="--check: allowed accuracy difference, percentage points (default %(default)s)")
    try:
        a = ap.parse_args(argv)
        at_least(a.tolerance, 0, "--tolerance")
        if not os.path.isdir(a.out_dir):
            raise UsageError("--out-dir %s is not a folder" % a.out_dir)
    except UsageError as e:
        print("python -m trainer.defaults: error: %s" % e, file=sys.stderr)
        return 2
    try:
        if a.check:
            ok, lines = check(a.out_dir, a.tolerance)
            print("\n".join(lines))
            return 0 if ok else 1
        regenerate(a.recordings, a.out_dir)
    except KeyboardInterrupt:
        print("python -m trainer.defaults: interrupted (Ctrl-C)", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
