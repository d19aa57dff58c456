"""Entry point on the board: copy as /main.py (see README "Deploy").

Builds the board HAL, the application (default weights device/trained/weights.py,
default configuration device/hand_config.py) and the serial link on the USB
CDC port (sys.stdin/stdout.buffer, `device.link.board_loop.Board` in MODE_RUN):
with no host the hand runs exactly as `app.run()`; a host can stream raw
samples (`trainer record --port`, the hand held still) or run HIL. Nothing is
printed while the link runs. Ctrl-C is off while it runs (0x03 is data);
Enter then Ctrl-C outside a frame (what mpremote sends) stops it for the
REPL. On any exit the motors stop, the servos keep their last position and
Ctrl-C works again.
"""


import micropython

from boards.board_entry import entry
from boards.pico.hal import PicoHAL
from device.link.links import LINK_TIMEOUT_MS, StdioLink


if hasattr(micropython, 'alloc_emergency_exception_buf'):   # not on the unix port
    micropython.alloc_emergency_exception_buf(100)   # tracebacks from the sampling IRQ


def open_link():
    """The USB CDC REPL port as the link."""
    return StdioLink(timeout_ms=LINK_TIMEOUT_MS)


build, main = entry(PicoHAL, lambda: open_link())     # boards.board_entry; open_link looked up per build


if __name__ == "__main__":
    main()
