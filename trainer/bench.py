"""Within-subject benchmark on the shared 3DC recordings.

`python -m trainer.bench [--data DIR] [--channels 0,3,7] [--window 128 --hop 64] [--json]`
fits `pNN_train.npz` (cycles 1-4) and scores `pNN_test.npz` (cycles 5-8, every
window) for each subject found, printing per-subject and mean accuracy of the
float net, the device integer net and the LDA baseline, their float/device
agreement and the fit time. Exits 0 with a message when the data is absent.
"""

import json
import os
import sys
import tempfile

import numpy as np

from trainer import fit

DATA = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                     "..", "..", "shared", "datasets", "3dc"))
SUBJECTS = range(1, 13)


def subjects(data):
    """(subject, train path, test path) of every subject with both files in `data`."""
    out = []
    for s in SUBJECTS:
        tr = os.path.join(data, "p%02d_train.npz" % s)
        te = os.path.join(data, "p%02d_test.npz" % s)
        if os.path.isfile(tr) and os.path.isfile(te):
            out.append((s, tr, te))
    return out


def run(data=DATA, channels="0,3,7", window=128, hop=64, seed=0, progress=None, **kw):
    """List of per-subject result dicts (see `trainer.fit.run_fit`) plus 'subject'."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for s, tr, te in subjects(data):
            r = fit.run_fit([tr], [te], os.path.join(tmp, "w%02d.py" % s), channels=channels,
                            window=window, hop=hop, seed=seed, **kw)
            r["subject"] = s
            rows.append(r)
            if progress:
                progress(r)
    return rows


COLUMNS = (("float", "test_accuracy_float"), ("device", "test_accuracy_device"),
           ("LDA", "test_accuracy_lda"), ("agree", "agreement"))


def table(rows):
    """Markdown table: per subject (accuracy %, agreement %) and mean."""
    head = "| subject | channels | " + " | ".join(c for c, _ in COLUMNS) + " | epochs | fit s |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 4)]
    for r in rows:
        lines.append("| p%02d | %s | %s | %d | %.1f |" % (r["subject"], ",".join(map(str, r["channels"])),
                                                        " | ".join("%.2f" % (100 * r[k]) for _, k in COLUMNS),
                                                        r["epochs"], r["fit_seconds"]))
    lines.append("| **mean** | | %s | %.0f | %.1f |" % (" | ".join(
        "**%.2f**" % (100 * np.mean([r[k] for r in rows])) for _, k in COLUMNS),
        np.mean([r["epochs"] for r in rows]), np.mean([r["fit_seconds"] for r in rows])))
    return "\n".join(lines)


def main(argv=None):
    from host.checks import Parser, UsageError

    p = Parser(prog="python -m trainer.bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--data", default=DATA, help="folder of pNN_{train,test}.npz (default %(default)s)")
    p.add_argument("--channels", default="0,3,7")
    p.add_argument("--window", type=int, default=128)
    p.add_argument("--hop", type=int, default=64)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="also print one JSON object (last line)")
    from host.checks import EXIT_INTERRUPTED
    try:
        a = p.parse_args(argv)
        from host import checks
        checks.window_hop(a.window, a.hop, "td3")
        checks.at_least(a.seed, 0, "--seed")
        if not os.path.isdir(a.data) or not subjects(a.data):
            print("trainer.bench: no 3DC recordings in %s; skipped" % a.data)
            return 0
        check_args(a)
        return _run(a)
    except (UsageError, fit.FitError) as e:
        print("python -m trainer.bench: error: %s" % e, file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("python -m trainer.bench: interrupted (Ctrl-C)", file=sys.stderr)
        return EXIT_INTERRUPTED


def check_args(a):
    """Options against the first subject's file, before any fit (UsageError)."""
    from host import checks
    from host.recording import load_recording
    from trainer import channels as chsel
    names = load_recording(subjects(a.data)[0][1]).channel_names
    try:
        chsel.parse(a.channels, names)
    except ValueError as e:
        raise checks.UsageError(str(e)) from None


def _run(a):

    def progress(r):
        print("p%02d: float %.2f%%  device %.2f%%  LDA %.2f%%  (%d epochs, %.1f s)"
              % (r["subject"], 100 * r["test_accuracy_float"], 100 * r["test_accuracy_device"],
                 100 * r["test_accuracy_lda"], r["epochs"], r["fit_seconds"]), file=sys.stderr)

    rows = run(a.data, a.channels, a.window, a.hop, a.seed, progress=progress)
    print("3DC within-subject (train cycles 1-4 -> test cycles 5-8), channels %s, window %d, hop %d, "
          "seed %d; accuracy %% over every test window" % (a.channels, a.window, a.hop, a.seed))
    print(table(rows))
    if a.json:
        keep = ("subject", "channels", "n_train", "n_test", "epochs", "fit_seconds",
                "test_accuracy_float", "test_accuracy_device", "test_accuracy_lda",
                "test_balanced_accuracy_device", "agreement")
        out = {"rows": [{k: r[k] for k in keep} for r in rows],
               "mean": {k: float(np.mean([r[k] for r in rows])) for _, k in COLUMNS}}
        print(json.dumps(out, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
