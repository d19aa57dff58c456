"""Training-data-only model comparison for the online control (3DC layout).

    python benchmarks/model_cv.py [--data DIR] [--channels 0,3,7] [--participants 1-12]
                                  [--configs td3:10,td3:20,hudgins4:10] [--json]

For every `*_train.npz` in DIR, `trainer.fit.run_fit` fits the network with
each feature set and hidden-layer width (FEATURES:HIDDEN) and calibrates the control by leave-one-repetition-out
replay of the TRAIN file only (test files are never opened); prints each
participant's cross-validated calibration cost and online scores per width,
and the pooled mean. Lower cost is better (`trainer.calibrate.cost`).
--confidence-always scores the search with the confidence rule on every window
(the device keeps its rule: a CV figure for the choice only).
"""

import argparse
import glob
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from host.checks import int_span  # noqa: E402

DATA = ROOT.parent / "shared" / "datasets" / "3dc"
KEYS = ("rest_onsets_per_min", "wrong_first", "within_500ms", "steady_correct")


def main(argv=None):
    ap = argparse.ArgumentParser(prog="benchmarks/model_cv.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=str(DATA))
    ap.add_argument("--channels", default="0,3,7")
    ap.add_argument("--participants", default="1-12")
    ap.add_argument("--configs", default="td3:10,td3:20,hudgins4:10,hudgins4:20",
                    help="FEATURES:HIDDEN candidates to compare (default %(default)s)")
    ap.add_argument("--confidence-always", action="store_true",
                    help="ablation: the calibration search scores the confidence threshold on every "
                    "window (onset_only False) instead of only at a start or switch")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    try:
        ids = int_span(a.participants, 1, 99, "--participants")
        widths = []
        for c in a.configs.split(","):
            fs, _, h = c.partition(":")
            if fs not in ("td3", "hudgins4", "fd8") or int(h) < 1:
                raise ValueError
            widths.append((fs, int(h)))
    except ValueError:
        print("benchmarks/model_cv.py: error: --participants like 1-12, --configs like td3:10,hudgins4:20", file=sys.stderr)
        return 2
    files = [p for p in sorted(glob.glob(os.path.join(a.data, "*_train.npz")))
             if any(os.path.basename(p).startswith("p%02d_" % i) for i in ids)]
    if not files:
        print("benchmarks/model_cv.py: error: no *_train.npz for those participants in %s" % a.data,
              file=sys.stderr)
        return 2
    import torch
    torch.set_num_threads(1)
    from trainer import fit
    if a.confidence_always:
        from trainer import calibrate
        real = calibrate.Streams.score

        def score(self, conf_q14, mult, vote_n, onset_k, onset_only=True):
            return real(self, conf_q14, mult, vote_n, onset_k, False)
        calibrate.Streams.score = score
    rows = []
    for path in files:
        name = os.path.basename(path)[:-len("_train.npz")]
        row = {"name": name}
        for fs, h in widths:
            r = fit.run_fit([path], (), None, channels=a.channels, hidden=h, model_kind="net",
                            feature_set=fs, progress=False)
            c = r["calibration"]
            row["%s:%d" % (fs, h)] = dict({k: c["cv"][k] for k in KEYS}, cost=c["cv_cost"])
            print("%s %s:%d: CV cost %.2f  %s" % (name, fs, h, c["cv_cost"],
                  "  ".join("%s %.3f" % (k, c["cv"][k] or 0) for k in KEYS)), flush=True)
        rows.append(row)
    keys = ["%s:%d" % w for w in widths]
    pooled = {k: sum(r[k]["cost"] for r in rows) / len(rows) for k in keys}
    print("mean CV cost: " + ", ".join("%s %.3f" % kv for kv in pooled.items()))
    best = {k: sum(min(keys, key=lambda q: r[q]["cost"]) == k for r in rows) for k in keys}
    print("per-user best: " + ", ".join("%s %d" % kv for kv in best.items())
          + "; mean of each user's best %.3f" % (sum(min(r[k]["cost"] for k in keys) for r in rows) / len(rows)))
    if a.json:
        print(json.dumps({"participants": rows, "mean_cost": pooled}, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
