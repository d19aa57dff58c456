"""Entry point on the board: copy as /main.py (see README "Deploy").

Builds the board HAL, the application (default weights device/weights.py,
default configuration device/hand_config.py) and the serial link on the USB
CDC port (sys.stdin/stdout.buffer, `device.link_main.Board` in MODE_RUN):
with no host the hand runs exactly as `app.run()`; a host can stream raw
samples (`trainer record --port`, the hand held still) or run HIL. Nothing is
printed while the link runs. Ctrl-C is off while it runs (0x03 is data);
Enter then Ctrl-C outside a frame (what mpremote sends) stops it for the
REPL. On any exit the motors stop, the servos keep their last position and
Ctrl-C works again.
"""

import gc

import micropython

from boards.pico.hal import PicoHAL
from device import protocol
from device.app import App
from device.link_main import LINK_TIMEOUT_MS, Board, StdioLink


if hasattr(micropython, 'alloc_emergency_exception_buf'):   # not on the unix port
    micropython.alloc_emergency_exception_buf(100)   # tracebacks from the sampling IRQ


def open_link():
    """The USB CDC REPL port as the link."""
    return StdioLink(timeout_ms=LINK_TIMEOUT_MS)


def build():
    """HAL, app and link board in MODE_RUN (app started, sampling on)."""
    hal = PicoHAL()
    app = App(hal)
    link = open_link()
    try:
        board = Board(link, app.model, hal=hal, app=app, mode=protocol.MODE_RUN)
    except BaseException:
        link.close()
        raise
    gc.collect()                # the loop allocates nothing from here on
    return board


def main(max_windows=None, max_steps=None):
    board = build()
    app = board.app
    try:
        board.run(max_windows, max_steps)
    finally:
        app.stop()
        board.link.close()
    return app


if __name__ == "__main__":
    main()
