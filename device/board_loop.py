"""The board's command loop: RUN (the prosthesis), streaming, idle; HIL on request.

    Board(link, app.model, hal=hal, app=app, mode=protocol.MODE_RUN).run()

`Board(link, model, hal=None, app=None)` answers commands (`device.frames`):
GET_INFO -> INFO (with the boot error, if any); START_STREAM / STOP_STREAM
-> `device.stream_mode` (needs a board HAL); SET_MODE HIL -> `device.hil`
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
link fault. `poll_link` handles at most LINK_POLL_FRAMES frames and reads at
most LINK_POLL_BYTES bytes per call, so a flood of frames cannot starve the
control loop.

Safety: no command moves the hand or clears a hold. SET_MODE RUN resumes from
where the hand is (`App.resume`: no posture change, hold kept until the
user's muscles leave it); streaming and idle hold the hand still
(`App.still`); a HIL run starts from the board's posture and hold state and
drives the board's outputs only with hand_config HIL_DRIVES_SERVOS (`device.hil`).
A host silent for more than HOST_TIMEOUT_MS while streaming or with the
board left idle (in HIL: the link's read timeout) is a link fault: the
board runs the hand again (RUN) from where it is, on hold.

A board (boards/*/main.py via `device.board_main`) has home mode RUN: with
no host the app runs exactly as `app.run()`; STOP_STREAM and the end of a
HIL run return to RUN from where the hand is. Any fault in the link path (an
exception out of a step, a command that fails, a silent host) is
`link_fault`: streaming and unprompted STATE frames stop, the app holds
(`App.fault(FAULT_LINK)`) and runs on standalone; after MAX_LINK_FAULTS
faults with no good frame between them the board stops reading the link.
A RUN board reads the link after each window or stream frame (and at least
every LINK_POLL_STEPS steps), not at every sample. A half frame older than
STALE_US is given up so later commands get through. The hardware watchdog
is fed by the app per healthy window, and by this loop per stream frame
or idle step. If the link sets `repl_escape` (the REPL port), Enter then
Ctrl-C (0x0D 0x03, what mpremote sends) outside a frame raises
KeyboardInterrupt.
"""

from device import frames as P
from device import payloads as _pl
from device import hand_config
from device.links import LINK_TIMEOUT_MS, LinkStop  # noqa: F401  (boards import it from here too)
from device.stream_mode import StreamMode, send_state
from device.ticks import ticks_diff

FIRMWARE = "myohand-link 0.2"
FAULT_LINK = 3              # App.hold_reason after a fault in the link path
STALE_US = 500000           # a half frame older than this (us) is given up on a RUN board
MAX_LINK_FAULTS = 16        # a RUN board stops reading the link after this many faults in a row
LINK_POLL_STEPS = 32        # a RUN board reads the link after every window or stream frame,
                            # and at least every this many loop steps (samples on a Pico)
LINK_POLL_FRAMES = 8        # frames handled per poll_link call at most ...
LINK_POLL_BYTES = 256       # ... and bytes read per call at most: the rest waits for the next pass
# payload lengths (min, max) of the commands with a fixed layout, bytes; outside: malformed
# (SIM_GESTURE: printable ASCII, at most 64 bytes)
_PAYLOAD_LEN = {P.C_GET_INFO: (0, 0), P.C_START_STREAM: (0, 3), P.C_STOP_STREAM: (0, 0),
                P.C_SET_MODE: (1, 2), P.C_SIM_GESTURE: (0, 64), P.C_KEEPALIVE: (0, 0)}
_CR = 0x0D
_CTRL_C = 0x03
SERVOS = 3                  # INFO of a board without a HAL (the HIL side of a simulation)
REGIONS = 3


class Board:
    """Command loop of a board (or of the device side of a HIL run)."""

    def __init__(self, link, model=None, hal=None, app=None, flags=P.IF_HIL,
                 firmware=FIRMWARE, cfg=None, mode=P.MODE_IDLE, boot_error=""):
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
        if hal is not None and app is None and not boot_error:
            from device.app import App
            app = App(hal, model, cfg)
        self.app = app
        self.stream = StreamMode(hal, link, self.enc, app) if hal is not None and not boot_error else None
        self.mode = P.MODE_IDLE
        self.state_every_window = False
        self.flags = flags | (P.IF_CLASSIFY_STREAM if self.stream is not None else 0)
        if boot_error:
            self.flags = (self.flags & ~P.IF_HIL) | P.IF_BOOT_ERROR
        self._hil_app = None
        ch = hal.channels if hal is not None else model.channels
        fs = hal.fs if hal is not None else model.fs
        amin = hal.adc_min if hal is not None else model.adc_min
        amax = hal.adc_max if hal is not None else model.adc_max
        self.info_base = (ch, fs, amin, amax,
                          hal.servos if hal is not None else SERVOS,
                          hal.regions if hal is not None else REGIONS)
        self.firmware = firmware
        self.done = False
        self.last_error = None
        self._pending_hil = False
        # a board whose home mode is RUN (boards/*/main.py): see the module docstring
        self.home = mode
        self.standalone = mode == P.MODE_RUN and hal is not None
        self.link_faults = 0            # link faults so far
        self.malformed = 0              # intact frames whose payload broke its layout (NAKed)
        self._fault_run = 0             # ... since the last frame handled without one
        self.offline = False            # MAX_LINK_FAULTS reached: the link is no longer read
        self.repl_escape = bool(getattr(link, "repl_escape", False))
        self.stale_us = STALE_US
        c = cfg if cfg is not None else hand_config
        self.host_timeout_us = c.HOST_TIMEOUT_MS * 1000
        self.boot_error = boot_error    # the application did not start: why (INFO carries it)
        self._esc = False
        self._rx_t = 0
        self._hil_fault = None
        self._link_due = True
        self._since_poll = 0
        if mode == P.MODE_RUN:
            self._enter(P.MODE_RUN)
        elif mode == P.MODE_HIL:
            self.mode = P.MODE_HIL
            self._pending_hil = True

    # --- replies ---
    def reply(self, t, payload_len):
        self.link.write(self.enc.buf, self.enc.finish(t, payload_len))

    def ack(self, cmd, seq, value=0):
        self.reply(P.T_ACK, _pl.put_ack(self.enc.buf, P.HEADER, cmd, seq, value))

    def nak(self, cmd, seq, err):
        self.reply(P.T_NAK, _pl.put_nak(self.enc.buf, P.HEADER, cmd, seq, err))

    def info(self):
        ch, fs, amin, amax, servos, regions = self.info_base
        m = self.model
        p = _pl.info_payload(ch, fs, amin, amax, servos, regions, self.mode, self.flags,
                           m.window, m.hop, self.firmware, m.class_names, self.boot_error)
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

    def _enter(self, mode):
        if self.stream is not None:
            self.stream.stop()
        if self.mode == P.MODE_HIL:
            self._adopt_hil()
        if mode == P.MODE_RUN:
            # from where the hand is; a hold stays until the user's muscles leave it
            self._resume()
        elif self.app is not None:
            self.app.still()
            if self.app.started:
                self.app.stop()
        self.mode = mode

    def _resume(self):
        """RUN on the board HAL from where the hand is: motion stopped, no
        posture change, hold state kept, the app's ring fed again."""
        if self.stream is not None:
            self.stream.stop()
        if self.mode == P.MODE_HIL:
            self._adopt_hil()
        self.app.resume()
        self.mode = P.MODE_RUN

    def _adopt_hil(self):
        from device.hil import adopt
        adopt(self)

    def link_fault(self, e):
        """A fault in the link path: streaming and unprompted STATE frames
        stop, the hand holds where it is (`App.fault(FAULT_LINK)`), and a RUN
        board goes on standalone; after MAX_LINK_FAULTS in a row (no good
        frame between them) it stops reading the link."""
        self.last_error = e
        if self.link_faults < 0x3FFFFFFF:
            self.link_faults += 1
        if self._fault_run < MAX_LINK_FAULTS:
            self._fault_run += 1
        self.state_every_window = False
        self._pending_hil = False
        app = self.app
        if app is None:
            raise e
        if self.standalone:
            self._resume()
        elif self.mode != P.MODE_IDLE:
            self._enter(P.MODE_IDLE)
        app.fault(FAULT_LINK)
        if self._fault_run >= MAX_LINK_FAULTS:
            self.offline = True

    # --- loop ---
    def poll_link(self):
        """Handle the frames that have arrived (non-blocking), at most
        LINK_POLL_FRAMES frames and LINK_POLL_BYTES bytes read per call, so
        no traffic can starve the control loop; what is left waits in the
        decoder or the link for the next call (`_link_due` asks for it)."""
        dec = self.dec
        rx = self.rx
        frames = 0
        n = 0                           # bytes read
        while True:
            if self._pending_hil:
                return                  # what follows belongs to the HIL run
            if frames >= LINK_POLL_FRAMES:
                self._link_due = True
                return
            t = dec.poll()
            if t != P.NONE:
                frames += 1
                self.safe_handle(dec)
                continue
            if n >= LINK_POLL_BYTES:
                self._link_due = True
                return
            got = self.link.read_available(rx)
            if not got:
                if self.standalone and dec.n != dec.r:
                    self._flush_stale()
                return
            if self.hal is not None:
                self._rx_t = self.hal.ticks_us()
            n += got
            if self.standalone and self.repl_escape:
                self._escape(rx, got)
            dec.feed(rx, 0, got)

    def _flush_stale(self):
        """Give up a half frame that has waited more than `stale_us` (a garbage
        header can announce a length that never comes); frames behind it are
        handled."""
        d = ticks_diff(self.hal.ticks_us(), self._rx_t)
        if 0 <= d <= self.stale_us:
            return
        dec = self.dec
        while dec.flush():
            while True:
                if dec.poll() == P.NONE:
                    break
                self.safe_handle(dec)

    def _escape(self, rx, got):
        """Enter then Ctrl-C outside a frame: KeyboardInterrupt (to the REPL)."""
        dec = self.dec
        if dec.n != dec.r:              # inside a frame: 0x0D 0x03 is data
            self._esc = False
            return
        e = self._esc
        for i in range(got):
            v = rx[i]
            if v == P.SYNC0:            # a frame starts: the rest is inside it
                e = False
                break
            if e and v == _CTRL_C:
                raise KeyboardInterrupt
            e = v == _CR
        self._esc = e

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
        if not self.offline:
            k = self._since_poll + 1
            if self._link_due or k >= LINK_POLL_STEPS or not self.standalone:
                self._link_due = False
                k = 0
                self.poll_link()
            self._since_poll = k
        if self._pending_hil:
            self._pending_hil = False
            self.run_hil()
            return
        mode = self.mode
        if mode == P.MODE_STREAM:
            if self.stream.poll():
                self._link_due = True
                self._feed()
            if self.standalone and self._silent():
                self.link_fault(LinkStop("host silent for more than %d ms while streaming"
                                         % (self.host_timeout_us // 1000)))
                return
            self.hal.poll()
        elif mode == P.MODE_RUN:
            if self.app.step():
                self._link_due = True
                if self.state_every_window:
                    send_state(self.link, self.enc, self.app, 0, self.app.decision)
        elif self.hal is not None:
            self._feed()                # idle: the loop runs, the hand is held
            if self.standalone and self._silent():
                # a host that left the board idle and went away gives the hand back
                self.link_fault(LinkStop("host silent for more than %d ms in idle mode"
                                         % (self.host_timeout_us // 1000)))
                return
            self.hal.poll()

    def _silent(self):
        return ticks_diff(self.hal.ticks_us(), self._rx_t) > self.host_timeout_us

    def _now(self):
        return self.hal.ticks_us() if self.hal is not None else 0

    def _feed(self):
        app = self.app
        if app is not None:
            app.guard.fed()

    def serve(self):
        while not self.done:
            self.step()

    def run(self, max_windows=None, max_steps=None):
        """A board's main loop: `step` until `done` (never, for a RUN board),
        until the app has processed `max_windows` more windows, or for
        `max_steps` steps; an exception out of a step is a `link_fault`.
        Returns the steps run. Allocation-free per step (no host, streaming)."""
        app = self.app
        end = -1
        if max_windows is not None:
            end = app.windows + max_windows
        n = 0
        while not self.done:
            if end >= 0 and app.windows >= end:
                break
            if max_steps is not None and n >= max_steps:
                break
            try:
                self.step()
            except Exception as e:
                self._fault(e)
            n += 1
        return n

    def _fault(self, e):
        if self.app is None:
            raise e
        try:
            self.link_fault(e)
        except Exception as e2:         # could not even resume: hold, stop reading
            self.last_error = e2
            self.offline = True
            self.app.fault(FAULT_LINK)

    def run_hil(self, inner=None):
        """App on a StreamHAL over this link until the mode changes or the
        stream ends (`device.hil`); loaded only when a host asks for HIL."""
        from device.hil import run_hil
        run_hil(self, inner)
