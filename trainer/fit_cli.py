"""`trainer fit` on the command line: the options, the call to
`trainer.fit.run_fit_select` (with `--board`, `trainer.board_fit` first) and
the report."""

import argparse
import json
import sys
import tempfile

from device import config
from trainer import fit, model

def _select_arg(v):
    try:
        return fit.parse_candidates(v)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _cmd_fit(args):
    sel = args.select or ()
    feat = {} if sel else dict(feature_set=args.features, hidden=args.hidden)
    with tempfile.TemporaryDirectory(prefix="myohand_fit_") as tmp:
        train, test = args.train, args.test or ()
        if args.board:          # the board-fitting step (trainer.board_fit): checks, resampling
            from trainer import board_fit
            train, test = board_fit.prepare(train, test, args.board, args.channels, tmp)
        r = fit.run_fit_select(
            train, test, args.out, channels=args.channels, window=args.window, hop=args.hop, seed=args.seed,
            trim_ms=fit.TRIM_MS if args.trim_ms is None else args.trim_ms,
            trim_end_ms=(args.trim_end_ms if args.trim_end_ms is not None else
                         fit.TRIM_END_MS if args.trim_ms is None else args.trim_ms),
            transform=args.transform, **feat, optimizer=args.optimizer, lr=args.lr,
            weight_decay=args.weight_decay, max_epochs=args.max_epochs, patience=args.patience,
            validation=args.validation, plot=args.plot, progress=not args.quiet and _tty(),
            calibrate=not args.no_calibration, model_kind=args.model, candidates=sel)
    _emit_fit(r, args)
    return 0


def _tty():
    """Progress bars only on a terminal (in a log they are one long line)."""
    return hasattr(sys.stderr, "isatty") and sys.stderr.isatty()


def _emit_fit(r, args):
    """The report, the boards the module runs on, and (--json) the result object last."""
    from trainer import board_fit
    from trainer.evaluate import _json_default, report_text
    line, fits = board_fit.fits_text(args.out)
    r["boards"] = fits
    r["board"] = args.board
    print(report_text(r))
    print(("fitted for %s; " % args.board if args.board else "") + line)
    if args.json:
        print(json.dumps(r, sort_keys=True, default=_json_default))
    sys.stdout.flush()


def add_parser(subparsers):
    """Register `fit` on an argparse subparsers object (`eval`: `trainer.evaluate`)."""
    p = subparsers.add_parser("fit", help="train on recordings and write a weights module",
                              description="Train the device network on TRAIN recordings (files or "
                              "folders of .npz), evaluate on TEST, write the weights module.")
    p.add_argument("train", nargs="+", metavar="TRAIN", help="recording files or folders")
    p.add_argument("--test", nargs="+", metavar="TEST", help="recordings scored after the fit (every window)")
    p.add_argument("--out", required=True, metavar="FILE", help="weights module to write (e.g. my_weights.py)")
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    from boards import profiles
    p.add_argument("--board", choices=profiles.BOARDS, metavar="BOARD",
                   help="fit for this board (%s): its channel count and sample rate (recordings at "
                   "another rate are resampled, with a warning); refuses a fit it could not run "
                   "(default: the report says which boards the module runs on)" % ", ".join(profiles.BOARDS))
    p.add_argument("--channels", default="all", help="all | 0,3,7 | ch01,ch04 | auto:K (greedy, LDA on validation)")
    p.add_argument("--window", type=int, default=fit.WINDOW, help="samples per window (default %(default)s)")
    p.add_argument("--hop", type=int, default=fit.HOP, help="samples between windows (default %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default %(default)s)")
    p.add_argument("--trim-ms", type=float, default=None,
                   help="training drops windows within this many ms of a run's start and end "
                   "(default: %g ms at the start, %g ms at the end)" % (fit.TRIM_MS, fit.TRIM_END_MS))
    p.add_argument("--trim-end-ms", type=float, default=None,
                   help="... but this many ms at the end (default: --trim-ms if given)")
    p.add_argument("--features", default=fit.FEATURE_SET, type=lambda v: fit.FEATURE_ALIASES.get(v, v),
                   choices=sorted(config.FEATURE_SETS),
                   help="td3 (the paper's time domain, alias td), fd8 (frequency domain, alias fd) "
                        "or hudgins4 (default %(default)s)")
    p.add_argument("--transform", default=fit.TRANSFORM, choices=config.INPUT_TRANSFORMS)
    p.add_argument("--hidden", type=int, default=model.HIDDEN, help="hidden units (default %(default)s)")
    p.add_argument("--optimizer", default=model.OPTIMIZER, choices=("lbfgs", "adam"),
                   help="full-batch L-BFGS or mini-batch Adam (default %(default)s)")
    p.add_argument("--lr", type=float, default=model.LR,
                   help="learning rate (default: 1.0 for L-BFGS, 0.01 for Adam)")
    p.add_argument("--weight-decay", type=float, default=model.WEIGHT_DECAY, help="default %(default)s")
    p.add_argument("--max-epochs", type=int, default=model.MAX_EPOCHS, help="default %(default)s")
    p.add_argument("--patience", type=int, default=model.PATIENCE, help="default %(default)s")
    p.add_argument("--validation", default="folds", choices=fit.VALIDATION,
                   help="early stopping: folds = leave one repetition out in turn (default), "
                   "last = hold out the last repetition, none = --max-epochs epochs")
    p.add_argument("--model", default="auto", choices=fit.MODELS,
                   help="net = the paper's network, lda = LDA through the same integer kernel, "
                   "auto = the lower cross-validated control cost (default)")
    p.add_argument("--select", type=_select_arg, metavar="F:H,...",
                   help="per-user choice of feature set and hidden width by the cross-validated "
                   "control cost on TRAIN, e.g. td3:10,td3:20,hudgins4:20 (overrides --features/--hidden; "
                   "ties go to the earlier one)")
    p.add_argument("--no-calibration", action="store_true",
                   help="write no control calibration (the device uses hand_config's defaults)")
    p.add_argument("--plot", metavar="FILE", help="write the confusion matrix as a PNG")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object (last line)")
    p.add_argument("--quiet", action="store_true", help="no progress bar (none when stderr is not a terminal)")
    p.set_defaults(func=_cmd_fit)
