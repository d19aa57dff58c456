"""The board's end of the link: command loop, streaming, HIL; and the entry
point a `micropython` (or CPython) subprocess runs over stdin/stdout.

    micropython -m device.link_main [--weights MODULE]     # MICROPYPATH=<repo>

On a board, instead of `app.run()` in main.py (prosthesis running, the link
answering on the USB serial port):

    Board(StdioLink(), hal=hal, app=app, mode=protocol.MODE_RUN).serve()

`Board(link, model, hal=None, app=None)` answers commands (`device.protocol`):
GET_INFO -> INFO; START_STREAM / STOP_STREAM -> `device.stream_mode` (needs
a board HAL); SET_MODE HIL -> an `App` on a `device.hal_stream.StreamHAL`
over the same link (lockstep with the desktop simulator, T_STATE after every
window) until SET_MODE to another mode or end of stream; SET_MODE RUN -> the
normal app loop on the board HAL (T_STATE per window if the optional second
payload byte has SF_STATE). C_SIM_GESTURE goes to
`on_sim_gesture` (a real board ignores it; `hal_sim.board_pty` overrides
it). LOAD_WEIGHTS is refused (ERR_UNSUPPORTED). A frame of another protocol
version gets NAK ERR_VERSION. Unknown commands get NAK ERR_UNKNOWN.

Link objects (duck-typed): `write(buf, n)` writes buf[:n]; `readinto(buf, n)`
blocks for at least one byte and returns the count (0: end of stream);
`read_available(buf)` returns the bytes read without blocking (0 if none).
`StdioLink` uses stdin/stdout on MicroPython (unix port or a board's USB
REPL, where Ctrl-C is disabled so binary frames pass) and on CPython.
`UartLink(uart)` wraps a `machine.UART`. Nothing here prints to stdout.
"""

import sys

from device import protocol as P
from device.hal_stream import LinkStop, StreamHAL
from device.stream_mode import StreamMode, send_state

FIRMWARE = "myohand-link 0.1"
_MICROPYTHON = sys.implementation.name == "micropython"


class StdioLink:
    """stdin/stdout as the link (pipes, a pty, or a board's USB CDC REPL)."""

    def __init__(self):
        if _MICROPYTHON:
            self._in = sys.stdin.buffer
            self._out = sys.stdout.buffer
            try:
                import micropython
                if sys.platform != "linux":
                    micropython.kbd_intr(-1)     # 0x03 is data on the link, not Ctrl-C
            except (ImportError, AttributeError):
                pass
            import select
            self._poll = select.poll()
            self._poll.register(sys.stdin, select.POLLIN)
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
            return self._in.readinto(buf, n) or 0
        data = self._os.read(self._fin, n)
        buf[:len(data)] = data
        return len(data)

    def read_available(self, buf):
        if _MICROPYTHON:
            for _, ev in self._poll.ipoll(0):
                if ev & self._pollin:
                    return self._in.readinto(buf, 1) or 0
            return 0
        import select
        if select.select([self._fin], [], [], 0)[0]:
            return self.readinto(buf, len(buf))
        return 0


class UartLink:
    """A `machine.UART` (or any stream with any/readinto/write) as the link."""

    def __init__(self, uart):
        self.uart = uart

    def write(self, buf, n):
        self.uart.write(buf, n)

    def readinto(self, buf, n):
        while not self.uart.any():
            pass
        return self.uart.readinto(buf, n) or 0

    def read_available(self, buf):
        k = self.uart.any()
        if not k:
            return 0
        return self.uart.readinto(buf, k if k < len(buf) else len(buf)) or 0


class Board:
    """Command loop of a board (or of the device side of a HIL run)."""

    def __init__(self, link, model=None, hal=None, app=None, flags=P.IF_HIL,
                 firmware=FIRMWARE, cfg=None, mode=P.MODE_IDLE):
        if model is None:
            from device import model as _model
            import device.weights
            model = _model.load_model(device.weights)
        self.link = link
        self.model = model
        self.hal = hal
        self.cfg = cfg
        self.enc = P.Encoder()
        self.dec = P.Decoder()
        self.rx = bytearray(64)
        if hal is not None and app is None:
            from device.app import App
            app = App(hal, model, cfg)
        self.app = app
        self.stream = StreamMode(hal, link, self.enc, app) if hal is not None else None
        self.mode = P.MODE_IDLE
        self.state_every_window = False
        self.flags = flags | (P.IF_CLASSIFY_STREAM if hal is not None else 0)
        self._hil_app = None
        ch = hal.channels if hal is not None else model.channels
        fs = hal.fs if hal is not None else model.fs
        amin = hal.adc_min if hal is not None else model.adc_min
        amax = hal.adc_max if hal is not None else model.adc_max
        self.info_base = (ch, fs, amin, amax,
                          hal.servos if hal is not None else StreamHAL.servos,
                          hal.regions if hal is not None else StreamHAL.regions)
        self.firmware = firmware
        self.done = False
        self.last_error = None
        self._pending_hil = False
        if mode == P.MODE_RUN:
            self._enter(P.MODE_RUN)
        elif mode == P.MODE_HIL:
            self.mode = P.MODE_HIL
            self._pending_hil = True

    # --- replies ---
    def reply(self, t, payload_len):
        self.link.write(self.enc.buf, self.enc.finish(t, payload_len))

    def ack(self, cmd, seq, value=0):
        self.reply(P.T_ACK, P.put_ack(self.enc.buf, P.HEADER, cmd, seq, value))

    def nak(self, cmd, seq, err):
        self.reply(P.T_NAK, P.put_nak(self.enc.buf, P.HEADER, cmd, seq, err))

    def info(self):
        ch, fs, amin, amax, servos, regions = self.info_base
        m = self.model
        p = P.info_payload(ch, fs, amin, amax, servos, regions, self.mode, self.flags,
                           m.window, m.hop, self.firmware, m.class_names)
        b = self.enc.buf
        for i in range(len(p)):
            b[P.HEADER + i] = p[i]
        self.reply(P.T_INFO, len(p))

    # --- commands ---
    def on_sim_gesture(self, name):
        """A real board ignores the simulator's gesture prompt."""
        return None

    def safe_handle(self, dec):
        """`handle`, but a frame that makes it fail gets NAK ERR_BAD_ARG
        instead of stopping the board loop."""
        t = dec.type
        seq = dec.seq
        try:
            return self.handle(dec)
        except Exception as e:
            self.last_error = e
            self.nak(t, seq, P.ERR_BAD_ARG)
            return False

    def handle(self, dec):
        """Act on the frame in `dec`; returns True if a HIL run must end."""
        t = dec.type
        seq = dec.seq
        b = dec.buf
        p = dec.pos
        n = dec.length
        if dec.version != P.VERSION:
            self.nak(t, seq, P.ERR_VERSION)
            return False
        if t == P.C_GET_INFO:
            self.info()
        elif t == P.C_START_STREAM:
            if self.stream is None or self.mode == P.MODE_HIL:
                self.nak(t, seq, P.ERR_MODE)
                return False
            k = b[p] if n > 0 else 0
            decim = b[p + 1] if n > 1 else 1
            flags = b[p + 2] if n > 2 else 0
            if self.stream.check(k, decim or 1) is not None:
                self.nak(t, seq, P.ERR_BAD_ARG)
                return False
            self.mode = P.MODE_STREAM
            self.ack(t, seq, self.stream.start(k, decim, flags))
        elif t == P.C_STOP_STREAM:
            if self.stream is not None:
                self.stream.stop()
            if self.mode == P.MODE_STREAM:
                self.mode = P.MODE_IDLE
            self.ack(t, seq, self.stream.frames if self.stream is not None else 0)
        elif t == P.C_SET_MODE:
            mode = b[p] if n > 0 else 255
            self.state_every_window = n > 1 and bool(b[p + 1] & P.SF_STATE)
            return self.set_mode(mode, t, seq)
        elif t == P.C_SIM_GESTURE:
            self.on_sim_gesture(bytes(b[p:p + n]).decode())
        elif t == P.C_LOAD_WEIGHTS:
            self.nak(t, seq, P.ERR_UNSUPPORTED)
        elif t == P.C_EMG_IN or t == P.C_FSR_IN:
            if self.mode != P.MODE_HIL:
                self.nak(t, seq, P.ERR_MODE)
        else:
            self.nak(t, seq, P.ERR_UNKNOWN)
        return False

    def set_mode(self, mode, t=P.C_SET_MODE, seq=0):
        if mode == P.MODE_HIL:
            if self.mode == P.MODE_HIL:
                self.ack(t, seq)
                return False
            if self.stream is not None:
                self.stream.stop()
            if self.app is not None and self.app.started:
                self.app.stop()         # the board's ADC is not used in HIL
            self.mode = P.MODE_HIL
            self.ack(t, seq)
            self._pending_hil = True
            return False
        if mode == P.MODE_RUN and self.app is None:
            self.nak(t, seq, P.ERR_UNSUPPORTED)
            return False
        if mode not in (P.MODE_IDLE, P.MODE_RUN, P.MODE_STREAM):
            self.nak(t, seq, P.ERR_BAD_ARG)
            return False
        if mode == P.MODE_STREAM:
            self.nak(t, seq, P.ERR_BAD_ARG)     # use START_STREAM (it carries the parameters)
            return False
        was_hil = self.mode == P.MODE_HIL
        self._enter(mode)
        self.ack(t, seq)
        return was_hil

    def _enter(self, mode):
        if self.stream is not None:
            self.stream.stop()
        if mode == P.MODE_RUN:
            app = self.app
            if app.hold:
                app.reset()
            elif app.started:           # back from streaming: the app's ring is fed again
                app.clf.reset()
                self.hal.start_emg(app.clf.ring)
            else:
                app.start()
        elif self.app is not None:
            if self.stream is not None:
                self.stream.hold_hand()
            if self.app.started:
                self.app.stop()
        self.mode = mode

    # --- loop ---
    def poll_link(self):
        """Handle every frame that has arrived (non-blocking)."""
        dec = self.dec
        rx = self.rx
        while True:
            if self._pending_hil:
                return                  # what follows belongs to the HIL run
            t = dec.poll()
            if t != P.NONE:
                self.safe_handle(dec)
                continue
            got = self.link.read_available(rx)
            if not got:
                return
            dec.feed(rx, 0, got)

    def wait_frame(self):
        """Block until one frame has arrived and handle it (end of stream: done)."""
        dec = self.dec
        rx = self.rx
        while True:
            t = dec.poll()
            if t != P.NONE:
                self.safe_handle(dec)
                return
            k = dec.need()
            got = self.link.readinto(rx, k if k < len(rx) else len(rx))
            if not got:
                self.done = True
                return
            dec.feed(rx, 0, got)

    def step(self):
        """One pass of the board loop."""
        if self.hal is None and self.mode == P.MODE_IDLE and not self._pending_hil:
            self.wait_frame()           # nothing else to do: block on the link
        self.poll_link()
        if self._pending_hil:
            self._pending_hil = False
            self.run_hil()
            return
        mode = self.mode
        if mode == P.MODE_STREAM:
            self.stream.poll()
            self.hal.poll()
        elif mode == P.MODE_RUN:
            if self.app.step() and self.state_every_window:
                send_state(self.link, self.enc, self.app, 0, self.app.decision)
        elif self.hal is not None:
            self.hal.poll()

    def serve(self):
        while not self.done:
            self.step()

    def run_hil(self, inner=None):
        """App on a StreamHAL over this link until the mode changes or the
        stream ends; T_STATE after every window."""
        from device.app import App
        ch, fs, amin, amax, servos, regions = self.info_base
        shal = StreamHAL(self.link, ch, fs, amin, amax, servos, regions, inner=inner or self.hal,
                         on_command=self.safe_handle, enc=self.enc, dec=self.dec)
        app = self._hil_app = App(shal, self.model, self.cfg)
        app.start()
        link = self.link
        enc = self.enc
        try:
            while True:
                if app.step():
                    send_state(link, enc, app, 4, app.decision)
        except LinkStop as e:
            if str(e) == "end of stream":
                self.done = True
            elif shal.error is not None:      # a malformed EMG_IN/FSR_IN ends the run
                self.last_error = shal.error
                self.nak(shal.error_type, shal.error_seq, P.ERR_BAD_ARG)
        finally:
            if self.mode == P.MODE_HIL:
                self.mode = P.MODE_IDLE


def _load_weights(name):
    from device import model as _model
    mod = __import__(name)
    for part in name.split(".")[1:]:
        mod = getattr(mod, part)
    return _model.load_model(mod)


def main(argv=None):
    """`--weights MODULE`: weights module to import (default device.weights);
    `--hil`: start in HIL mode without waiting for SET_MODE."""
    if argv is None:
        argv = sys.argv[1:]
    name = "device.weights"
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
            sys.stderr.write("device.link_main: unknown argument %r\n" % a)
            sys.exit(2)
    board = Board(StdioLink(), _load_weights(name), mode=P.MODE_HIL if hil else P.MODE_IDLE)
    board.serve()


if __name__ == "__main__":
    main()
