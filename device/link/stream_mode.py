"""The board's streaming mode: raw EMG counts over the link at full rate.

`StreamMode(hal, link, enc, app)` is driven by `device.link.board_loop.Board`:
`start(n, decim, flags)` on C_START_STREAM, `poll()` from the board loop,
`stop()` on C_STOP_STREAM. Samples come from the board's ADC through the HAL
(`hal.start_emg` fills a ring of `n * decim`-sample blocks); each block
becomes one T_SAMPLES frame of `n` samples (every `decim`-th), ENC_12-packed
when the counts fit 12 bits, numbered by the index of its first sample. If the
loop falls behind and the ring overwrites a block, the block is lost and the
next frame's index jumps by it (the desktop counts the gap; nothing is filled).

What the hand does while streaming: it does not move. On start the hand's
motion stops (targets = commanded positions), the servo pulses are rewritten
at the last commanded position after every frame (so they stay refreshed and
never go limp), and the coin motors are off. Classification stops by
default (the classifier's ring is not fed); with SF_CLASSIFY the classifier
keeps running on the same samples and SF_STATE frames report its class and
confidence, but nothing it decides reaches the servos or motors.

Per-frame path (`poll`) allocates nothing: packing, framing and the write
(`link.write(buf, n)`) work in the preallocated encoder buffer.
"""

from array import array

from device import config
from device.link import frames as P
from device.link import payloads as _pl
from device.ringbuf import RingBuffer, wrap_add

DEFAULT_SAMPLES = 32        # samples per T_SAMPLES frame (see the budget in host.protocol)
SF_CLASSIFY = P.SF_CLASSIFY
RING_BLOCKS = 8             # ring capacity in blocks (8 x 32 samples = 128 ms at 2 kHz)


class StreamMode:
    def __init__(self, hal, link, enc, app=None):
        self.hal = hal
        self.link = link
        self.enc = enc
        self.app = app
        self.channels = hal.channels
        self.adc_min = hal.adc_min
        if hal.adc_min >= 0:
            self.kind = P.ENC_12 if hal.adc_max <= 4095 else P.ENC_16
        else:
            self.kind = P.ENC_S16           # signed counts (e.g. the 3DC layout)
        self.ring = None
        self.active = False
        self.n = 0
        self.decim = 1
        self.flags = 0
        self.index = 0          # index of the next sample sent (mod 2**30)
        self.frames = 0         # T_SAMPLES frames sent
        self.lost = 0           # samples lost to ring overruns
        self._overruns = 0
        self._frame = array("H", bytes(2 * self.channels))
        self._push = None
        self._push_ring = None

    def check(self, n, decim):
        """Error text for bad START_STREAM arguments, or None."""
        if n == 0:
            n = DEFAULT_SAMPLES
        if not 1 <= decim <= 16:
            return "decim %d outside 1..16" % decim
        top = _pl.max_samples(self.channels, self.kind, self.enc.max_payload)
        if not 1 <= n <= top:
            return "samples per frame %d outside 1..%d" % (n, top)
        if n * decim > config.MAX_WINDOW:
            return "samples per frame x decim = %d exceeds %d" % (n * decim, config.MAX_WINDOW)
        return None

    def start(self, n, decim, flags):
        """Enter streaming (arguments already `check`ed); returns the first index (0)."""
        if n == 0:
            n = DEFAULT_SAMPLES
        if decim == 0:
            decim = 1
        if self.app is not None:
            self.app.still()
        block = n * decim
        r = self.ring
        if r is None or r.window != block:
            r = RingBuffer(self.channels, block, block, self.hal.adc_min, self.hal.adc_max,
                           RING_BLOCKS * block)
            self.ring = r
        r.clear()
        self.n = n
        self.decim = decim
        self.flags = flags
        self.index = 0
        self._overruns = 0
        app = self.app
        if app is not None and flags & SF_CLASSIFY:
            app.clf.reset()
        self.hal.start_emg(r)
        self.active = True
        return 0

    def stop(self):
        """Leave streaming: sampling off; the hand stays held until the board
        changes mode."""
        if self.active:
            self.hal.stop_emg()
        self.active = False

    def poll(self):
        """Send every complete block as a T_SAMPLES frame; returns frames sent."""
        if not self.active:
            return 0
        ring = self.ring
        sent = 0
        while True:
            s = ring.next_window()
            if s < 0:
                break
            if ring.overruns != self._overruns:
                skipped = (ring.overruns - self._overruns) * self.n
                self._overruns = ring.overruns
                self.lost = wrap_add(self.lost, skipped)
                self.index = wrap_add(self.index, skipped)
            self._send(s)
            sent += 1
        return sent

    def _send(self, s):
        ring = self.ring
        enc = self.enc
        b = enc.buf
        n = self.n
        c_n = self.channels
        kind = self.kind
        step = self.decim
        rb = ring.buf
        stride = ring.stride
        lo = self.adc_min
        length = _pl.put_samples_header(b, P.HEADER, self.index, c_n, n, kind)
        data = P.HEADER + P.SAMPLE_HEADER
        j = 0
        k = s
        for _ in range(n):
            base = k
            for c in range(c_n):
                _pl.put_value(b, data, j, rb[base] + lo, kind)
                base += stride
                j += 1
            k += step
        total = enc.finish(P.T_SAMPLES, length)
        self.link.write(b, total)
        self.frames = wrap_add(self.frames, 1)
        self.index = wrap_add(self.index, n)
        app = self.app
        if app is None:
            return
        app.motion.still()          # pulses refreshed where they are (if live)
        if self.flags & SF_CLASSIFY:
            self._classify(s)

    def _classify(self, s):
        app = self.app
        ring = self.ring
        rb = ring.buf
        stride = ring.stride
        lo = self.adc_min
        frame = self._frame
        push = self._push
        if push is None or self._push_ring is not app.clf.ring:
            push = self._push = app.clf.ring.push_frame     # bound once, not per frame
            self._push_ring = app.clf.ring
        k = s
        for _ in range(self.n * self.decim):
            base = k
            for c in range(self.channels):
                frame[c] = rb[base] + lo
                base += stride
            push(frame)
            k += 1
        while True:
            c = app.clf.step()
            if c < 0:
                break
            app.raw_class = c
            app.confidence = app.clf.confidence
            if self.flags & P.SF_STATE:
                send_state(self.link, self.enc, app, 2, -1)


def send_state(link, enc, app, flags, decision):
    """T_STATE frame of `app` (flags bit0 hold, bit1 streaming, bit2 HIL,
    bit3 ST_STORE_FAULT: the last posture-store write failed)."""
    if app.hold:
        flags |= 1
    if app.posture.failing:
        flags |= P.ST_STORE_FAULT
    n = _pl.put_state(enc.buf, P.HEADER, app.windows, decision, app.raw_class, app.confidence,
                    flags, app.angles, app.duty, app.forces, app.faults,
                    app.lost_windows, app.bad_reason, app.bad_channel)
    link.write(enc.buf, enc.finish(P.T_STATE, n))
