"""Link objects of the board loop (`device.link.board_loop.Board`): the byte
stream to the host.

Contract (duck-typed): `write(buf, n)` writes buf[:n]; `readinto(buf, n)`
waits for at least one byte and returns the count (0: end of stream or
silence longer than the link's timeout); `read_available(buf)` returns the
bytes read without blocking (0 if none); `close()`; optional
`repl_escape` (the REPL port: Enter then Ctrl-C outside a frame stops the
loop: `escape`). `StdioLink` uses stdin/stdout on MicroPython (unix port or a board's
USB REPL, where Ctrl-C is disabled so binary frames pass) and on CPython.
`UartLink(uart)` wraps a `machine.UART`; `NullLink` is no channel at all (the
board runs standalone). Nothing here prints to stdout.
"""

import sys

from device.link.frames import SYNC0
from device.hand_config import HOST_TIMEOUT_MS as LINK_TIMEOUT_MS

_MICROPYTHON = sys.implementation.name == "micropython"
_EIO = 5
_CR = 0x0D
_CTRL_C = 0x03


def escape(dec, rx, got, e):
    """Enter then Ctrl-C (0x0D 0x03, what mpremote sends) in rx[:got] outside
    a frame of decoder `dec`: KeyboardInterrupt (to the REPL). `e`: the byte
    before rx was that Enter; returns the same for rx's last byte."""
    if dec.n != dec.r:              # inside a frame: 0x0D 0x03 is data
        return False
    for i in range(got):
        v = rx[i]
        if v == SYNC0:              # a frame starts: the rest is inside it
            return False
        if e and v == _CTRL_C:
            raise KeyboardInterrupt
        e = v == _CR
    return e


class LinkStop(Exception):
    """A HIL run ends (end of stream, the mode changed) or the host went silent."""


class StdioLink:
    """stdin/stdout as the link (pipes, a pty, or a board's USB CDC REPL).

    `timeout_ms` >= 0: `readinto` waits at most that long for a byte and
    returns 0 (end of stream) on silence, reading one byte per call (-1:
    block). On a board (not the unix port) Ctrl-C is off while the link
    is open, `repl_escape` is set, and `close()` turns Ctrl-C back on.
    `stdin`/`stdout` (MicroPython): other byte streams, e.g. io.IOBase
    stand-ins in tests (Ctrl-C is left alone then)."""

    def __init__(self, timeout_ms=-1, stdin=None, stdout=None):
        self.timeout_ms = timeout_ms
        self.repl_escape = False
        self._kbd = None
        if _MICROPYTHON:
            self._in = stdin if stdin is not None else sys.stdin.buffer
            self._out = stdout if stdout is not None else sys.stdout.buffer
            try:
                import micropython
                if sys.platform != "linux" and stdin is None:
                    micropython.kbd_intr(-1)     # 0x03 is data on the link, not Ctrl-C
                    self._kbd = micropython
                    self.repl_escape = True
            except (ImportError, AttributeError):
                pass
            import select
            self._poll = select.poll()
            self._poll.register(stdin if stdin is not None else sys.stdin, select.POLLIN)
            self._pollin = select.POLLIN
            for _ in self._poll.ipoll(0):        # allocate ipoll's result tuple now
                pass
        else:
            import os
            self._os = os
            self._fin = sys.stdin.fileno()
            self._fout = sys.stdout.fileno()

    def write(self, buf, n):
        if _MICROPYTHON:
            self._out.write(buf, n)
        else:
            mv = memoryview(buf)[:n]
            while len(mv):
                mv = mv[self._os.write(self._fout, mv):]

    def readinto(self, buf, n):
        if _MICROPYTHON:
            if self.timeout_ms < 0:
                return self._in.readinto(buf, n) or 0
            for _ in self._poll.ipoll(self.timeout_ms):
                return self._in.readinto(buf, 1) or 0
            return 0                            # silence: end of stream
        if self.timeout_ms >= 0:
            import select
            if not select.select([self._fin], [], [], self.timeout_ms / 1000)[0]:
                return 0
        data = self._os.read(self._fin, n)
        buf[:len(data)] = data
        return len(data)

    def read_available(self, buf):
        """Bytes waiting (one per call on MicroPython), 0 if none; a pty whose
        other end is closed (EIO) has no host: 0."""
        if _MICROPYTHON:
            for _, ev in self._poll.ipoll(0):
                if ev & self._pollin:
                    try:
                        return self._in.readinto(buf, 1) or 0
                    except OSError as e:
                        if e.errno == _EIO:
                            return 0
                        raise
            return 0
        import select
        if select.select([self._fin], [], [], 0)[0]:
            try:
                data = self._os.read(self._fin, len(buf))
            except OSError as e:
                if e.errno == _EIO:
                    return 0
                raise
            buf[:len(data)] = data
            return len(data)
        return 0

    def close(self):
        """Ctrl-C interrupts again (if this link turned it off)."""
        if self._kbd is not None:
            self._kbd.kbd_intr(3)
            self._kbd = None


class UartLink:
    """A `machine.UART` (or any stream with any/readinto/write) as the link.
    `readinto` waits at most `timeout_ms` for a byte (0 returned: silence,
    the end of a HIL run), never forever."""

    def __init__(self, uart, timeout_ms=LINK_TIMEOUT_MS):
        self.uart = uart
        self.timeout_ms = timeout_ms
        self.repl_escape = False

    def write(self, buf, n):
        self.uart.write(buf, n)

    def readinto(self, buf, n):
        import time
        t0 = time.ticks_ms()
        while not self.uart.any():
            if time.ticks_diff(time.ticks_ms(), t0) > self.timeout_ms:
                return 0
        return self.uart.readinto(buf, n) or 0

    def read_available(self, buf):
        k = self.uart.any()
        if not k:
            return 0
        return self.uart.readinto(buf, k if k < len(buf) else len(buf)) or 0

    def close(self):
        pass


class NullLink:
    """No serial channel: the board runs standalone (nothing read, writes dropped)."""

    repl_escape = False

    def write(self, buf, n):
        pass

    def read_available(self, buf):
        return 0

    def readinto(self, buf, n):
        return 0

    def close(self):
        pass
