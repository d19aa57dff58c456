"""Entry point a `micropython` (or CPython) subprocess runs over stdin/stdout:
the device side of `hal_sim.bridge` (HIL in lockstep with the simulator).

    micropython -m device.link.link_main [--weights MODULE] [--hil]     # MICROPYPATH=<repo>

The board loop itself is `device.link.board_loop.Board`, the links
`device.link.links`, HIL `device.link.hil`; this module re-exports them for older
imports. A board's main.py imports `device.board_main`, not this file.
"""

import sys

from device.link import frames as P
from device.link.board_loop import (FAULT_LINK, FIRMWARE, LINK_POLL_STEPS, MAX_LINK_FAULTS,  # noqa: F401
                               STALE_US, Board)
from device.link.links import LINK_TIMEOUT_MS, LinkStop, StdioLink, UartLink  # noqa: F401


def _load_weights(name):
    from device import model as _model
    mod = __import__(name)
    for part in name.split(".")[1:]:
        mod = getattr(mod, part)
    return _model.load_model(mod)


def main(argv=None):
    """`--weights MODULE`: weights module to import (default device.trained.weights);
    `--hil`: start in HIL mode without waiting for SET_MODE."""
    if argv is None:
        argv = sys.argv[1:]
    name = "device.trained.weights"
    hil = False
    i = 0
    while i < len(argv):
        a = argv[i]
        if a == "--weights" and i + 1 < len(argv):
            name = argv[i + 1]
            i += 2
        elif a == "--hil":
            hil = True
            i += 1
        else:
            sys.stderr.write("device.link.link_main: unknown argument %r\n" % a)
            sys.exit(2)
    board = Board(StdioLink(), _load_weights(name), mode=P.MODE_HIL if hil else P.MODE_IDLE)
    board.serve()


if __name__ == "__main__":
    main()
