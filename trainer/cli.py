"""`trainer` console script: one subcommand per module.

Each module in SUBCOMMANDS that exists defines `add_parser(subparsers)`,
registering its subcommand(s) with `set_defaults(func=handler)`; a handler
takes the parsed args and returns the exit status. `fit`/`eval` live in
`trainer.fit`; `record` and `compare` are picked up from `trainer.record`
and `trainer.compare` once those modules exist.
"""

import argparse
import importlib
import importlib.util
import sys

SUBCOMMANDS = ("trainer.fit", "trainer.record", "trainer.compare")


def build_parser():
    parser = argparse.ArgumentParser(prog="trainer", description="myohand desktop trainer")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in SUBCOMMANDS:
        if importlib.util.find_spec(name) is not None:
            importlib.import_module(name).add_parser(sub)
    return parser


def main(argv=None):
    """Entry point; returns (and exits with) the status: 0 ok, 2 bad input."""
    args = build_parser().parse_args(argv)
    from trainer.fit import FitError
    from trainer.recording import RecordingError
    try:
        status = args.func(args)
    except (FitError, RecordingError) as e:
        print("trainer %s: error: %s" % (args.command, e), file=sys.stderr)
        status = 2
    return status


if __name__ == "__main__":
    sys.exit(main())
