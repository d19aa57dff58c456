"""The paper's Table 1 on the shared 3DC data: `trainer compare` (td3 vs fd8)
within subject, pNN_train -> pNN_test, for all 12 participants, plus the
MicroPython feature-extraction times from benchmarks/device_bench.py.

    python benchmarks/compare_3dc.py [--channels 0,3,7] [--participants 1-12] [--json]

Skips (exit 0) when ../shared/datasets/3dc is absent.
"""

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from host import checks  # noqa: E402
from host.checks import Parser, UsageError  # noqa: E402
from host.recording import load_recording  # noqa: E402
from trainer import channels as chsel  # noqa: E402
from trainer import compare, fit  # noqa: E402

DATA = ROOT.parent / "shared" / "datasets" / "3dc"


def main(argv=None):
    ap = Parser(prog="benchmarks/compare_3dc.py", description=__doc__,
                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=str(DATA))
    ap.add_argument("--channels", default="0,3,7")
    ap.add_argument("--participants", default="1-12", help="e.g. 1-12, 3 or 1,4,7")
    ap.add_argument("--json", action="store_true")
    try:
        a = ap.parse_args(argv)
        parts = checks.int_span(a.participants, 1, 12, "--participants")
        data = Path(a.data)
        if not data.is_dir():
            print("3DC data not found at %s: skipped" % data)
            return 0
        missing = [p for p in parts if not (data / ("p%02d_train.npz" % p)).is_file()
                   or not (data / ("p%02d_test.npz" % p)).is_file()]
        if missing:
            checks.fail("--participants: no p%02d_train.npz / p%02d_test.npz in %s"
                        % (missing[0], missing[0], data))
        names = load_recording(data / ("p%02d_train.npz" % parts[0])).channel_names
        try:
            chsel.parse(a.channels, names)
        except ValueError as e:
            checks.fail(str(e))
        return _run(a, data, parts)
    except (UsageError, fit.FitError) as e:
        print("benchmarks/compare_3dc.py: error: %s" % e, file=sys.stderr)
        return checks.EXIT_USAGE
    except KeyboardInterrupt:
        print("benchmarks/compare_3dc.py: interrupted (Ctrl-C)", file=sys.stderr)
        return checks.EXIT_INTERRUPTED


def _run(a, data, parts):
    per = {}
    for p in parts:
        tr, te = data / ("p%02d_train.npz" % p), data / ("p%02d_test.npz" % p)
        res = compare.compare([tr], [te], channels=a.channels, bench=False)
        per["p%02d" % p] = res["pipelines"]
        row = res["pipelines"]
        print("p%02d  td3 %.1f%% (device %.1f%%, LDA %.1f%%, %d ep, %.1f s)   fd8 %.1f%% (device %.1f%%, LDA %.1f%%, %d ep, %.1f s)"
              % (p, 100 * row["td3"]["accuracy_float"], 100 * row["td3"]["accuracy_device"],
                 100 * row["td3"]["accuracy_lda"], row["td3"]["epochs"], row["td3"]["train_seconds"],
                 100 * row["fd8"]["accuracy_float"], 100 * row["fd8"]["accuracy_device"],
                 100 * row["fd8"]["accuracy_lda"], row["fd8"]["epochs"], row["fd8"]["train_seconds"]),
              flush=True)
    mean = {fs: {k: float(np.mean([per[s][fs][k] for s in per]))
                 for k in ("accuracy_float", "accuracy_device", "accuracy_lda", "epochs", "train_seconds")}
            for fs in compare.PIPELINES}
    bench, note = compare.bench_micropython()
    for fs in compare.PIPELINES:
        mean[fs]["complexity"] = compare.COMPLEXITY[fs]
        mean[fs]["network"] = next(iter(per.values()))[fs]["network"]
        if bench:
            for impl, t in bench["pipelines"][fs]["impls"].items():
                mean[fs]["features_us_%s" % impl] = t["features_us"]
    print()
    print(compare.table({"pipelines": mean, "bench_note": note}))
    if a.json:
        print(json.dumps({"participants": per, "mean": mean, "channels": a.channels}, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
