"""Preallocated ring buffer of raw EMG counts that hands out windows in place.

Layout: one `array('H')` of `channels * 2 * capacity` slots, planar. Each
sample is written twice, at slot i and i + capacity of its channel's block
(a mirrored ring), so every window of up to `capacity` samples is contiguous:
channel c of the window starting at slot s occupies
`buf[c * stride + s : c * stride + s + window]`, with `stride = 2 * capacity`.

Slots hold `count - adc_min` (0..span), so kernels only ever load unsigned
16-bit words. One writer (`push_frame`, possibly from an IRQ) and one reader
(`next_window`) share no read-modify-write state: the writer advances
`written`, the reader advances its own window end; both wrap at 2**30
without ever forming 2**30 itself (a long int, i.e. a heap allocation, on a
32-bit port: fatal in a hard IRQ with the heap locked).

Overruns: when the reader has fallen so far behind that the oldest samples
of its next window were overwritten, `next_window` skips to the newest
complete window and adds the windows it skipped to `overruns` (also
`lost`, which the application drains with `take_lost()`). A window handed
out with little margin can still be overwritten while the kernels read it:
`intact()` after the kernels says whether the writer stayed clear of it (a
torn window is dropped and counted like a skipped one).
"""

from array import array

from device import config

try:
    from micropython import const
except ImportError:         # CPython
    def const(x):
        return x

_MASK = const(0x3FFFFFFF)   # counters wrap at 2**30 (config.SMALL_INT)
_HALF = const(0x20000000)   # lags beyond half the wrap are "not yet ready"


def _zeros(n):
    """array('H') of n zeros without an n-sized temporary (`bytes(2 * n)`
    would need a second block that size: on a board compiling device/ from
    .py the heap may not have two): a range has a length, so the array is
    allocated once, then cleared (once, when the ring is built)."""
    if n > 65536:
        return array("H", bytes(2 * n))
    a = array("H", range(n))
    for i in range(n):
        a[i] = 0
    return a


def wrap_add(a, n):
    """(a + n) mod 2**30 for 0 <= a < 2**30, 0 <= n < 2**30, without ever
    forming a value >= 2**30 (a long int on a 32-bit port)."""
    room = _MASK - a
    if n > room:
        return n - room - 1
    return a + n


def wrap_diff(a, b):
    """a - b for two counters mod 2**30, as -2**29 .. 2**29 - 1 (small ints)."""
    d = (a - b) & _MASK
    if d >= _HALF:
        d = d - _HALF - _HALF
    return d


class RingBuffer:
    """`channels` x `capacity` ring of ADC counts cut into `window`-sample
    windows every `hop` samples (counts, samples)."""

    def __init__(self, channels=config.CHANNELS, window=config.WINDOW,
                 hop=config.HOP, adc_min=config.ADC_MIN, adc_max=config.ADC_MAX,
                 capacity=0):
        if not 1 <= channels <= config.MAX_CHANNELS:
            raise ValueError("channels must be 1..%d, got %r" % (config.MAX_CHANNELS, channels))
        if not 2 <= window <= config.MAX_WINDOW:
            raise ValueError("window must be 2..%d samples, got %r" % (config.MAX_WINDOW, window))
        if not 1 <= hop <= window:
            raise ValueError("hop must be 1..window (%d), got %r" % (window, hop))
        span = adc_max - adc_min
        if not 0 < span <= config.MAX_SPAN:
            raise ValueError("ADC range %r..%r must span 1..%d counts" % (adc_min, adc_max, config.MAX_SPAN))
        if capacity == 0:
            capacity = 2 * window
        if capacity < window + hop:
            raise ValueError("capacity %d < window + hop (%d)" % (capacity, window + hop))
        self.channels = channels
        self.window = window
        self.hop = hop
        self.adc_min = adc_min
        self.span = span
        self.capacity = capacity
        self._slack = capacity - window     # lag beyond this means overwritten samples
        self.stride = 2 * capacity
        self.buf = _zeros(channels * self.stride)
        self.clear()

    def clear(self):
        """Forget all samples; the next window needs `window` fresh samples."""
        self._w = 0                 # next slot to write, 0..capacity-1
        self.written = 0            # frames written, mod 2**30 (writer only)
        self._end = self.window     # frame count at which the next window ends (reader only)
        self._cur = 0               # frame count at which the window handed out last ends
        self.overruns = 0           # windows skipped or torn because the reader fell behind
        self.lost = 0               # ... not yet taken by `take_lost()`

    def start_at(self, written):
        """Start the counters at `written` (0 <= written < 2**30) instead of 0:
        tests and benchmarks run the wrap at 2**30 without waiting 6 days."""
        self.clear()
        self.written = written & _MASK
        self._end = wrap_add(self.written, self.window)

    def push_frame(self, frame):
        """Append one frame: `frame[c]` is channel c's raw count. Raises
        ValueError naming the channel if a count is outside adc_min..adc_max."""
        if len(frame) != self.channels:
            raise ValueError("frame has %d counts for %d channels" % (len(frame), self.channels))
        w = self._w
        cap = self.capacity
        buf = self.buf
        lo = self.adc_min
        span = self.span
        base = 0
        for c in range(self.channels):
            v = frame[c] - lo
            if v < 0 or v > span:
                raise ValueError("channel %d: ADC count %r outside %d..%d"
                                 % (c, frame[c], lo, lo + span))
            buf[base + w] = v
            buf[base + w + cap] = v
            base += self.stride
        w += 1
        self._w = 0 if w == cap else w
        n = self.written
        self.written = 0 if n == _MASK else n + 1

    def slot(self):
        """Slot a bulk writer (DMA, the simulator) fills next: frame i of its
        block goes to slot (slot() + i) % capacity and, mirrored, + capacity,
        as `count - adc_min`; then it calls `commit(n)`."""
        return self._w

    def commit(self, n):
        """Account for `n` frames written in place by a bulk writer."""
        self._w = (self._w + n) % self.capacity
        self.written = wrap_add(self.written, n)

    def _lag(self):
        # frames written past the end of the next window (negative: not ready)
        return wrap_diff(self.written, self._end)

    def ready(self):
        """True when a window is complete and not yet handed out."""
        return self._lag() >= 0

    def next_window(self):
        """Slot of the next window's first sample (channel 0), or -1 if none is
        ready. Advances by `hop`. If the writer overwrote part of the window the
        reader skips to the newest complete window and counts the windows it
        skipped in `overruns` and `lost`."""
        end = self._end
        written = self.written
        lag = (written - end) & _MASK
        if lag >= _HALF:
            return -1
        hop = self.hop
        if lag >= self._slack:              # the next sample would tear it
            skip = lag // hop               # newest complete window: lag < hop
            self.overruns = wrap_add(self.overruns, skip)
            if self.lost < _HALF:
                self.lost += skip
            end = wrap_add(end, skip * hop)
            lag -= skip * hop
        start = self._w - lag - self.window
        if start < 0:
            start += self.capacity
        self._cur = end
        room = _MASK - end                  # inline `wrap_add(end, hop)` (per window)
        self._end = end + hop if hop <= room else hop - room - 1
        return start

    def intact(self):
        """True if the window handed out last was not overwritten (even in
        part) by the writer since; call after the kernels have read it. A
        torn window counts as one overrun."""
        d = (self.written - self._cur) & _MASK      # inline `wrap_diff(...) <= _slack`
        if d <= self._slack or d >= _HALF:
            return True
        self.overruns = wrap_add(self.overruns, 1)
        if self.lost < _HALF:
            self.lost += 1
        return False

    def take_lost(self):
        """Windows skipped or torn since the last call (and reset to 0)."""
        n = self.lost
        self.lost = 0
        return n
