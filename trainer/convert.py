"""`trainer convert`: CSV/TSV files or folders of one file per gesture -> a
recording (.npz, the format `trainer fit` reads). See `host.tabular`.

    trainer convert emg.csv --fs 1000 --out emg.npz                    # label column in the file
    trainer convert open.csv --label open --fs 1000 --out open.npz      # one gesture per file
    trainer convert libemg_subject1/ --fs 1000 --classes rest,open,grasp --out s1.npz   # R_0_C_2.csv ...
"""

import os
import sys

from host import checks, tabular
from host.recording import save_recording

ConvertError = tabular.TabularError


def _adc_range(text):
    try:
        lo, hi = (int(v) for v in text.replace("..", ":").split(":"))
    except ValueError:
        raise checks.UsageError("--adc-range %r: give LOW:HIGH counts, e.g. 0:4095" % text) from None
    if not lo < hi:
        raise checks.UsageError("--adc-range %r: LOW must be below HIGH" % text)
    return lo, hi


def _names(text, option):
    if text is None:
        return None
    out = [t.strip() for t in text.split(",")]
    if any(not t for t in out):
        raise checks.UsageError("%s %r has an empty entry" % (option, text))
    return out


def _cmd(args):
    checks.positive(args.fs, "--fs")
    checks.positive(args.scale, "--scale")
    checks.out_file(args.out, "--out", force=args.force, exts=(".npz",))
    for p in args.inputs:
        if not os.path.exists(p):
            raise checks.UsageError("INPUT %s: no such file or folder" % p)
    if args.label is not None and args.label_column is not None:
        raise checks.UsageError("give --label (one gesture per file) or --label-column, not both")
    rec, notes = tabular.convert(
        args.inputs, fs=args.fs, label_column=args.label_column, label=args.label,
        class_names=_names(args.classes, "--classes"), channels=_names(args.channels, "--channels"),
        adc_range=_adc_range(args.adc_range) if args.adc_range else None, scale=args.scale,
        delimiter=args.delimiter, subject=args.subject, session=args.session)
    for n in notes:
        print("note: " + n, file=sys.stderr)
    save_recording(args.out, rec)
    rec.path = args.out
    print("wrote %s" % rec.describe())
    return 0


def add_parser(subparsers):
    p = subparsers.add_parser("convert", help="CSV/TSV files or per-gesture folders -> a recording (.npz)",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="CSV/TSV files or folders of them")
    p.add_argument("--out", required=True, metavar="FILE.npz", help="recording to write")
    p.add_argument("--fs", type=float, default=None,
                   help="sample rate in Hz (required unless the file says: '# fs = 1000' or a time column)")
    p.add_argument("--label-column", default=None, metavar="COL",
                   help="column (name or index) holding the gesture of each sample "
                        "(default: a column named label/class/gesture)")
    p.add_argument("--label", default=None, metavar="NAME", help="the one gesture of every sample")
    p.add_argument("--classes", default=None, metavar="LIST",
                   help="class names in index order (needed when labels are numbers)")
    p.add_argument("--channels", default=None, metavar="COLS",
                   help="EMG columns, names or indices (default: every other numeric column)")
    p.add_argument("--adc-range", default=None, metavar="LOW:HIGH", help="ADC counts range, e.g. 0:4095")
    p.add_argument("--scale", type=float, default=None,
                   help="counts per unit for non-integer data (stored as round(value * scale))")
    p.add_argument("--delimiter", default=None, help="column separator (default: from the file)")
    p.add_argument("--subject", default="", help="subject id stored in the recording")
    p.add_argument("--session", default="", help="session id stored in the recording")
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    p.set_defaults(func=_cmd)
