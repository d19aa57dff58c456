"""Front-end gain fitted per subject, and what it does to the rail.

    python benchmarks/gain_fitting.py [--subjects 2,4,...] [--weights FILE] [--json]

For each subject (default hal_sim.subjects.DEFAULT_SUBJECTS): the gain
`hal_sim.fitting` fits from its fitting session (peak and quietest rest RMS
there, counts), and the hold windows of `python -m hal_sim --fast --subject
N --gain G --json` at the paper's 1000 and at the fitted gain:

  all      with the shipped weights (or --weights; every signal check: their per-user
           QUALITY_* limits were fitted on one subject at one gain, so a
           subject at another gain can hold on "contact"/"dropout" too);
  rail     with the shipped weights minus their QUALITY_* block
           (`rail_only_weights`: the device then keeps only hand_config's
           rail and flat rules): the holds the ADC's rail causes.

The classifier's accuracy is not the point here (the shipped weights were
trained on one subject); the rail is. With --json the last line is
{subject: {...}}.
"""

import json
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from hal_sim.emg import GAIN as PAPER_GAIN  # noqa: E402
from host.checks import EXIT_USAGE, Parser, UsageError, int_span, weights_file  # noqa: E402


def rail_only_weights(path, src=None):
    """Write the weights module `src` (default the shipped device/trained/weights.py)
    without its QUALITY_* block to `path` (the device then applies only the
    rail and flat rules of hand_config); returns `path`."""
    from device import model as dmodel
    from trainer import export
    if src is None:
        import device.trained.weights as mod
    else:
        mod = export.load_weights_module(src)
    qm = export.from_module(mod)
    quality = {n for n, _ in dmodel.quality_fields(True)} | {"QUALITY_CHECKSUM"}
    fields = {k: v for k, v in qm.fields.items() if k not in quality}
    export.write_weights_module(path, export.QuantModel(fields, qm.meta))
    return path


def hold_windows(subject, gain, weights=None):
    """(hold windows, last bad reason) of `python -m hal_sim --fast --subject N --gain G --json`."""
    cmd = [sys.executable, "-m", "hal_sim", "--fast", "--subject", str(subject), "--gain", str(gain), "--json"]
    if weights:
        cmd += ["--weights", str(weights)]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, check=True)
    res = json.loads(r.stdout.strip().splitlines()[-1])
    return int(res["hold_windows"]), res.get("bad_reason")


def rail_holds(subject, gain=None):
    """Hold windows of `python -m hal_sim --fast --subject N` at `gain`
    (default: the subject's fitted gain) under the rail and flat rules only
    (`rail_only_weights`)."""
    from hal_sim.fitting import fitted_gain
    if gain is None:
        gain = fitted_gain(subject).gain
    with tempfile.TemporaryDirectory() as tmp:
        return hold_windows(subject, gain, rail_only_weights(os.path.join(tmp, "rail_only.py")))[0]


def main(argv=None):
    from hal_sim.fitting import fitted_gain
    from hal_sim.subjects import DEFAULT_SUBJECTS
    ap = Parser(prog="benchmarks/gain_fitting.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--subjects", default=",".join(map(str, DEFAULT_SUBJECTS)),
                    help="subject seeds (default DEFAULT_SUBJECTS: %(default)s)")
    ap.add_argument("--weights", metavar="FILE", default=None, help="weights module (default device/trained/weights.py)")
    ap.add_argument("--json", action="store_true", help="last line: {subject: figures}")
    try:
        a = ap.parse_args(argv)
        subjects = int_span(a.subjects, 0, 10 ** 5, "--subjects")
        if a.weights is not None:
            weights_file(a.weights, "--weights")
    except UsageError as e:
        print("benchmarks/gain_fitting.py: error: %s" % e, file=sys.stderr)
        return EXIT_USAGE
    out = {}
    print("subject  fitted  peak  rest  | holds at 1000: all  rail | at fitted: all  rail")
    with tempfile.TemporaryDirectory() as tmp:
        rail_w = rail_only_weights(os.path.join(tmp, "rail_only.py"), a.weights)
        for s in subjects:
            fit = fitted_gain(s)
            row = {"gain": fit.gain, "peak_counts": round(float(fit.peak_counts.max()), 1),
                   "rest_rms_counts": round(float(fit.rest_rms_counts.min()), 2),
                   "peak_ok": fit.peak_ok, "rest_ok": fit.rest_ok}
            for tag, g in (("1000", PAPER_GAIN), ("fitted", fit.gain)):
                row["holds_%s" % tag], row["reason_%s" % tag] = hold_windows(s, g, a.weights)
                row["rail_holds_%s" % tag] = hold_windows(s, g, rail_w)[0]
            out[s] = row
            print("%7d  %6d  %4.0f  %4.1f  |  %17d %5d | %14d %5d%s"
                  % (s, fit.gain, row["peak_counts"], row["rest_rms_counts"], row["holds_1000"],
                     row["rail_holds_1000"], row["holds_fitted"], row["rail_holds_fitted"],
                     "" if fit.peak_ok and fit.rest_ok else "  (%s)" % fit.describe().split("; ")[-1]))
    n = len(out)
    print("rail holds at 1000: %d of %d subjects hold (%d windows); at the fitted gain: %d (%d windows)"
          % (sum(r["rail_holds_1000"] > 0 for r in out.values()), n, sum(r["rail_holds_1000"] for r in out.values()),
             sum(r["rail_holds_fitted"] > 0 for r in out.values()), sum(r["rail_holds_fitted"] for r in out.values())))
    if a.json:
        print(json.dumps(out, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
