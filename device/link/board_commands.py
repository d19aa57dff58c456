"""Command dispatch of `device.link.board_loop.Board` (the `Commands` half of it).

`Board` answers commands (`device.link.frames`):
GET_INFO -> INFO (with the boot error, if any); START_STREAM / STOP_STREAM
-> `device.link.stream_mode` (needs a board HAL); SET_MODE HIL -> `device.link.hil`
(loaded only then); SET_MODE RUN -> the normal app loop on the board HAL
(T_STATE per window if the optional second payload byte has SF_STATE);
KEEPALIVE -> nothing (the host is there). C_SIM_GESTURE goes to
`on_sim_gesture` (a real board ignores it; `hal_sim.board_pty` overrides
it). LOAD_WEIGHTS is refused (ERR_UNSUPPORTED). A frame of another protocol
version gets NAK ERR_VERSION. Unknown commands get NAK ERR_UNKNOWN.

Link hygiene: SET_MODE to the mode the board is in is acked and changes
nothing (the pipeline is not reset). An intact frame whose payload breaks its
layout (a length outside `_PAYLOAD_LEN`, a SIM_GESTURE that is not printable
ASCII) is counted (`malformed`) and answered NAK ERR_BAD_ARG; it is not a
link fault.

Safety: no command moves the hand or clears a hold (`device.link.board_modes`).
"""

from device.link import frames as P

# payload lengths (min, max) of the commands with a fixed layout, bytes; outside: malformed
# (SIM_GESTURE: printable ASCII, at most 64 bytes)
_PAYLOAD_LEN = {P.C_GET_INFO: (0, 0), P.C_START_STREAM: (0, 3), P.C_STOP_STREAM: (0, 0),
                P.C_SET_MODE: (1, 2), P.C_SIM_GESTURE: (0, 64), P.C_KEEPALIVE: (0, 0)}


class Commands:
    """What `Board` does with a frame (mixed into `Board`)."""

    def on_sim_gesture(self, name):
        """A real board ignores the simulator's gesture prompt."""
        return None

    def safe_handle(self, dec):
        """`handle`, but a frame that makes it fail gets NAK ERR_BAD_ARG
        instead of stopping the board loop. Every intact command is taken:
        a host that reconnects restarts its sequence numbers at 0, which the
        decoder would otherwise drop as duplicates of the previous session."""
        dec.reset_seq()
        t = dec.type
        seq = dec.seq
        if self.hal is not None:
            self._rx_t = self.hal.ticks_us()     # a command (also one inside a HIL run)
        try:
            r = self.handle(dec)
            self._fault_run = 0
            return r
        except Exception as e:
            self.last_error = e
            self.nak(t, seq, P.ERR_BAD_ARG)
            if self.standalone:
                if self.mode == P.MODE_HIL:
                    self._hil_fault = e
                    return True         # ends the HIL run, which then holds the hand
                self.link_fault(e)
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
        r = _PAYLOAD_LEN.get(t)
        bad = r is not None and not r[0] <= n <= r[1]
        if t == P.C_SIM_GESTURE:
            for i in range(p, p + n):
                if not 0x20 <= b[i] <= 0x7E:
                    bad = True
        if bad:                         # an intact frame whose payload breaks its layout
            if self.malformed < 0x3FFFFFFF:
                self.malformed += 1
            self.nak(t, seq, P.ERR_BAD_ARG)
            return False
        if t == P.C_GET_INFO:
            self.info()
        elif self.boot_error and t != P.C_KEEPALIVE:
            self.nak(t, seq, P.ERR_BOOT)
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
            self._rx_t = self._now()
            self.ack(t, seq, self.stream.start(k, decim, flags))
        elif t == P.C_STOP_STREAM:
            if self.stream is not None:
                self.stream.stop()
            if self.mode == P.MODE_STREAM:
                if self.standalone:
                    self._resume()      # back home: RUN from where the hand is held
                else:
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
        elif t == P.C_KEEPALIVE:
            pass                        # bytes arrived: the host-silence clock restarts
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
        if mode == self.mode:
            self.ack(t, seq)                    # already there: nothing is reset
            return False
        was_hil = self.mode == P.MODE_HIL
        self._enter(mode)
        self.ack(t, seq)
        return was_hil
