"""Entry point on the board: copy as /main.py (see README "Deploy").

Builds the board HAL, the application (default weights device/trained/weights.py,
default configuration device/hand_config.py) and the serial link on the REPL
port (`device.link.board_loop.Board` in MODE_RUN): UART0 through the DevKit's
USB-serial chip at 115200 baud on a classic ESP32 (`--baud 115200` on the
desktop), native USB CDC on an ESP32-S2/S3. With no host the hand runs
exactly as `app.run()`; a host can stream raw samples (`trainer record
--port`, the hand held still) or run HIL. Nothing is printed while the link
runs (ESP-IDF log output is switched off). Ctrl-C is off while it runs (0x03
is data); Enter then Ctrl-C outside a frame (what mpremote sends) stops it
for the REPL. On any exit the motors stop, the servos keep their last
position and Ctrl-C works again.
"""


import micropython

from boards.board_entry import entry
from boards.esp32.hal import Esp32HAL
from device.link.links import LINK_TIMEOUT_MS, StdioLink


if hasattr(micropython, 'alloc_emergency_exception_buf'):   # not on the unix port
    micropython.alloc_emergency_exception_buf(100)


def open_link():
    """The REPL port as the link; ESP-IDF logging off so it cannot write
    into the frames."""
    try:
        import esp
        esp.osdebug(None)
    except (ImportError, AttributeError):
        pass
    return StdioLink(timeout_ms=LINK_TIMEOUT_MS)


build, main = entry(Esp32HAL, lambda: open_link())     # boards.board_entry; open_link looked up per build


if __name__ == "__main__":
    main()
