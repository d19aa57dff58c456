"""The board's command loop: RUN (the prosthesis), streaming, idle; HIL on request.

    Board(link, app.model, hal=hal, app=app, mode=protocol.MODE_RUN).run()

`Board(link, model, hal=None, app=None)` answers commands (`device.link.frames`;
dispatch in `device.link.board_commands`, mode changes and the link-fault policy
in `device.link.board_modes`). `poll_link` handles at most LINK_POLL_FRAMES frames
and reads at most LINK_POLL_BYTES bytes per call, so a flood of frames cannot
starve the control loop.

A board (boards/*/main.py via `device.board_main`) has home mode RUN: with
no host the app runs exactly as `app.run()`; STOP_STREAM and the end of a
HIL run return to RUN from where the hand is. A RUN board reads the link
after each window or stream frame (and at least every LINK_POLL_STEPS
steps), not at every sample. A half frame older than
STALE_US is given up so later commands get through. The hardware watchdog
is fed by the app per healthy window, and by this loop per stream frame
or idle step. If the link sets `repl_escape` (the REPL port), Enter then
Ctrl-C outside a frame raises KeyboardInterrupt (`device.link.links.escape`).
"""

from device.link import frames as P
from device.link import payloads as _pl
from device.link.board_commands import _PAYLOAD_LEN, Commands  # noqa: F401
from device.link.board_modes import MAX_LINK_FAULTS, Modes  # noqa: F401
from device.config import FAULT_LINK  # noqa: F401  (App.hold_reason after a fault in the link path)
from device.link.links import LINK_TIMEOUT_MS, LinkStop, escape  # noqa: F401  (boards import it from here too)
from device.link.stream_mode import send_state
from device.ticks import ticks_diff

FIRMWARE = "myohand-link 0.2"
STALE_US = 500000           # a half frame older than this (us) is given up on a RUN board
LINK_POLL_STEPS = 32        # a RUN board reads the link after every window or stream frame,
                            # and at least every this many loop steps (samples on a Pico)
LINK_POLL_FRAMES = 8        # frames handled per poll_link call at most ...
LINK_POLL_BYTES = 256       # ... and bytes read per call at most: the rest waits for the next pass
SERVOS = 3                  # INFO of a board without a HAL (the HIL side of a simulation)
REGIONS = 3


class Board(Commands, Modes):
    """Command loop of a board (or of the device side of a HIL run)."""

    def __init__(self, link, model=None, hal=None, app=None, flags=P.IF_HIL,
                 firmware=FIRMWARE, cfg=None, mode=P.MODE_IDLE, boot_error=""):
        from device.link.board_init import init
        init(self, link, model, hal, app, flags, firmware, cfg, mode, boot_error)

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
                self._esc = escape(dec, rx, got, self._esc)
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

    def run_hil(self, inner=None):
        """App on a StreamHAL over this link until the mode changes or the
        stream ends (`device.link.hil`); loaded only when a host asks for HIL."""
        from device.link.hil import run_hil
        run_hil(self, inner)
