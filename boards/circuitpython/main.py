"""Entry point on the board: copy as /main.py, and boot.py as /boot.py (see
README "Deploy").

Builds the board HAL, the application (default weights device/trained/weights.py,
default configuration device/hand_config.py) and the serial link
(`device.link.board_loop.Board` in MODE_RUN) on the second USB CDC interface,
`usb_cdc.data`, which boot.py enables; the REPL console stays separate, so
Ctrl-C and print() never touch the frames. Without boot.py the link falls
back to the console (Ctrl-C off while it runs where this CircuitPython has
`micropython.kbd_intr`; Enter then Ctrl-C outside a frame stops it), or to
no link at all. With no host the hand runs exactly as `app.run()`; a host can
stream raw samples (`trainer record --port`, the hand held still) or run HIL.
On any exit the motors stop and the servos keep their last position.
"""


import supervisor

from boards.board_entry import entry
from boards.circuitpython.hal import CircuitPythonHAL
from device.link.links import LINK_TIMEOUT_MS, NullLink

_TICKS_MASK = (1 << 29) - 1      # supervisor.ticks_ms() wraps at 2**29
WRITE_TIMEOUT_S = 0.05           # a host that does not read costs the loop at most this per frame


class CdcLink:
    """A `usb_cdc.Serial` as the link (`device.link.links` link contract).

    Reads never wait (`timeout` 0; CircuitPython's readinto takes no
    length, so `readinto(buf, n)` reads one byte per call, waiting at most
    `timeout_ms` for it: 0 = end of stream, a HIL host gone). Writes wait at
    most WRITE_TIMEOUT_S. `console=True`: the REPL port, Ctrl-C off until
    `close()`, `repl_escape` on."""

    def __init__(self, serial, timeout_ms=LINK_TIMEOUT_MS, console=False):
        self.s = serial
        serial.timeout = 0
        serial.write_timeout = WRITE_TIMEOUT_S
        self.timeout_ms = timeout_ms
        self._one = bytearray(1)
        self._kbd = None
        self.repl_escape = console
        if console:
            import micropython
            micropython.kbd_intr(-1)
            self._kbd = micropython

    def write(self, buf, n):
        self.s.write(buf, n)

    def read_available(self, buf):
        if self.repl_escape:            # the console: one byte at a time, so what
            one = self._one             # follows Enter+Ctrl-C stays for the REPL
            if not self.s.readinto(one):
                return 0
            buf[0] = one[0]
            return 1
        return self.s.readinto(buf) or 0

    def readinto(self, buf, n):
        s = self.s
        one = self._one
        t0 = supervisor.ticks_ms()
        while not s.readinto(one):
            if (supervisor.ticks_ms() - t0) & _TICKS_MASK > self.timeout_ms:
                return 0
        buf[0] = one[0]
        return 1

    def close(self):
        if self._kbd is not None:
            self._kbd.kbd_intr(3)
            self._kbd = None


def open_link():
    """usb_cdc.data if boot.py enabled it; else the console if Ctrl-C can be
    turned off; else no link."""
    import usb_cdc
    if usb_cdc.data is not None:
        return CdcLink(usb_cdc.data)
    try:
        import micropython
        micropython.kbd_intr
    except (ImportError, AttributeError):
        return NullLink()
    if usb_cdc.console is None:
        return NullLink()
    try:
        supervisor.status_bar.console = False     # no title escapes between the frames
    except AttributeError:
        pass
    return CdcLink(usb_cdc.console, console=True)


build, main = entry(CircuitPythonHAL, lambda: open_link())     # boards.board_entry; open_link looked up per build


if __name__ == "__main__":
    main()
