"""`trainer` console script: one subcommand per module, imported only when used.

    trainer fit | eval | compare | record | monitor | convert  [options]

COMMANDS names each subcommand's module (which defines `add_parser(sub)`
registering it with `set_defaults(func=handler)`) and its one-line help. Only
the module of the command given is imported, so `trainer --help`, `record`,
`eval`, `monitor` and `convert` never import torch (only `fit` and `compare`,
which train nets, do). Before the handler runs, CHECKS[command] validates the
arguments (`host.checks`), so a mistake is reported before any long work.

Every user mistake ends in one line on stderr, `trainer CMD: error: ...`, and
exit status 2, and so does a missing extra (`install myohand[train] for
trainer fit ...`, `host.extras`); Ctrl-C at any moment ends in one line and
status 130.
"""

import argparse
import importlib
import sys

from host import checks
from host.checks import EXIT_INTERRUPTED, EXIT_USAGE, UsageError

# name: (module, one-line help)
COMMANDS = {
    "fit": ("trainer.fit_cli", "train on recordings and write a weights module"),
    "eval": ("trainer.evaluate", "score a weights module on recordings"),
    "compare": ("trainer.compare", "time- vs frequency-domain pipeline (the paper's Table 1)"),
    "record": ("trainer.record", "guided recording session from a board over serial"),
    "monitor": ("trainer.monitor", "live view of a board: EMG, decision, angles, forces, vibration"),
    "convert": ("trainer.convert", "CSV/TSV files or per-gesture folders -> a recording (.npz)"),
    "refit": ("trainer.refit", "adapt a weights module to a short new recording (re-fit in a minute)"),
}


class Parser(argparse.ArgumentParser):
    """argparse, but a usage mistake is one line (UsageError), not usage + error."""

    def error(self, message):
        raise UsageError("%s: error: %s (see %s --help)" % (self.prog, message, self.prog))


def build_parser(command=None, full=False):
    """The parser; with `command` only that subcommand's module is imported
    (the others are listed by name and help); `full` imports them all."""
    parser = Parser(prog="trainer", description="myohand desktop trainer")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True
    done = set()
    for name, (module, text) in COMMANDS.items():
        if name in done:
            continue
        if full or name == command:
            before = set(sub.choices)
            importlib.import_module(module).add_parser(sub)
            done.update(set(sub.choices) - before)
        else:
            sub.add_parser(name, help=text, add_help=False)
    return parser


def _command_of(argv):
    for a in argv:
        if not a.startswith("-"):
            return a if a in COMMANDS else None
    return None


# --- argument checks per command (before any work) ---

def _check_fit(a):
    checks.data_paths(a.train, "TRAIN")
    checks.data_paths(a.test, "--test")
    checks.out_file(a.out, "--out", force=a.force, exts=(".py",))
    checks.plot_file(a.plot)
    checks.window_hop(a.window, a.hop, a.features)
    for v, name in ((a.trim_ms, "--trim-ms"), (a.trim_end_ms, "--trim-end-ms")):
        if v is not None:                   # None: fit's defaults
            checks.at_least(v, 0, name)
    checks.at_least(a.hidden, 1, "--hidden")
    checks.at_least(a.patience, 1, "--patience")
    checks.at_least(a.weight_decay, 0, "--weight-decay")
    checks.positive(a.lr, "--lr")
    _check_channels_syntax(a.channels)


def _check_channels_syntax(spec):
    """What can be checked of --channels before the recordings are read."""
    s = (spec or "").strip()
    if not s:
        raise UsageError("--channels is empty (all, 0,3,7, names, or auto:K)")
    if s.startswith("auto:"):
        try:
            k = int(s[5:])
        except ValueError:
            raise UsageError("--channels %r: auto:K needs an integer K" % spec) from None
        if k < 1:
            raise UsageError("--channels %r: K must be >= 1" % spec)
    elif any(not t.strip() for t in s.split(",")):
        raise UsageError("--channels %r has an empty entry" % spec)


def _check_eval(a):
    checks.weights_file(a.weights, "WEIGHTS")
    checks.data_paths(a.data, "DATA")
    checks.plot_file(a.plot)


def _check_compare(a):
    checks.data_paths(a.train, "TRAIN")
    checks.data_paths(a.test, "--test")
    checks.window_hop(a.window, a.hop, None)    # both pipelines run, fd8 included
    _check_channels_syntax(a.channels)


CHECKS = {"fit": _check_fit, "eval": _check_eval, "compare": _check_compare,
          "refit": lambda a: importlib.import_module("trainer.refit").check_args(a)}


def _user_errors():
    """Exception types that are the user's input problems (one line, status 2)."""
    from host.recording import RecordingError
    from device.model import WeightsError
    types = [UsageError, RecordingError, WeightsError]
    for module, name in (("trainer.evaluate", "FitError"), ("trainer.record", "RecordError"),
                         ("trainer.convert", "ConvertError"), ("trainer.monitor", "MonitorError")):
        mod = sys.modules.get(module)
        if mod is not None:
            types.append(getattr(mod, name))
    return tuple(types)


def main(argv=None):
    """Entry point; returns (and exits with) the status: 0 ok, 2 bad input, 130 Ctrl-C."""
    argv = sys.argv[1:] if argv is None else list(argv)
    prog = "trainer"
    try:
        command = _command_of(argv)
        if command is not None:
            prog = "trainer " + command
        args = build_parser(command).parse_args(argv)
        check = CHECKS.get(args.command)
        if check is not None:
            check(args)
        return args.func(args)
    except KeyboardInterrupt:
        print("%s: interrupted (Ctrl-C)" % prog, file=sys.stderr)
        return EXIT_INTERRUPTED
    except SystemExit as e:          # --help (0) or a handler's sys.exit
        return e.code if isinstance(e.code, int) else (0 if e.code is None else EXIT_USAGE)
    except BrokenPipeError:          # `trainer ... | head`
        return 0
    except ModuleNotFoundError as e:
        from host import extras
        mod = extras.missing(e)
        if mod is None:
            raise
        print("%s: error: %s" % (prog, extras.message(mod, prog)), file=sys.stderr)
        return EXIT_USAGE
    except Exception as e:
        if isinstance(e, _user_errors()):
            msg = str(e)
            if not msg.startswith(prog):
                msg = "%s: error: %s" % (prog, msg)
            print(msg.replace("\n", " "), file=sys.stderr)
            return EXIT_USAGE
        if isinstance(e, OSError):
            print("%s: error: %s" % (prog, e), file=sys.stderr)
            return EXIT_USAGE
        raise


if __name__ == "__main__":
    sys.exit(main())
