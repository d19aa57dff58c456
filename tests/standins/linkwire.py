"""Stand-in serial line for board main loops under the unix MicroPython.

`Wire(clock, script)`: what a host sends, released by a clock: `script` is a
list of (at, bytes); the bytes become readable once `clock()` (any int, e.g.
ADC reads so far = samples elapsed) reaches `at`. What the board writes is
kept in `out[:nout]` (hex dump with `hexout()`). Reading and writing are
allocation-free, so they run under `micropython.heap_lock()`.

Port-shaped fronts on one wire:
- `Stdin(wire)` / `Stdout(wire)`: io.IOBase streams like a MicroPython
  board's sys.stdin.buffer / sys.stdout.buffer (poll-able through `ioctl`),
  for `device.link_main.StdioLink(stdin=..., stdout=...)`;
- `Serial(wire)`: like CircuitPython's usb_cdc.Serial (readinto(buf) without
  a length, `timeout`, `write_timeout`, `in_waiting`, `connected`).
"""

import io
from array import array

_POLL = 3               # MP_STREAM_POLL
_POLL_RD = 0x0001
_EINVAL = 22


class Wire:
    def __init__(self, clock, script=(), cap=1 << 18):
        data = bytearray()
        ats = []
        ends = []
        last = -(1 << 29)
        for at, chunk in script:
            if at < last:
                raise ValueError("Wire script: times must not decrease (%d after %d)" % (at, last))
            last = at
            data.extend(chunk)
            ats.append(at)
            ends.append(len(data))
        self.data = bytes(data)
        self.ats = array("i", ats)
        self.ends = array("i", ends)
        self.k = 0              # script chunks released
        self.limit = 0          # bytes released
        self.pos = 0            # bytes read by the board
        self.out = bytearray(cap)
        self.nout = 0
        self.clock = clock
        self.reads = 0          # readinto calls that returned bytes

    def available(self):
        c = self.clock()
        k = self.k
        ats = self.ats
        while k < len(ats) and ats[k] <= c:
            self.limit = self.ends[k]
            k += 1
        self.k = k
        return self.limit - self.pos

    def finished(self):
        """Every scripted byte has been released and read."""
        return self.k == len(self.ats) and self.pos == len(self.data)

    def take(self, buf, n):
        a = self.available()
        if n > a:
            n = a
        d = self.data
        p = self.pos
        for i in range(n):
            buf[i] = d[p + i]
        self.pos = p + n
        if n:
            self.reads += 1
        return n

    def put(self, buf, n):
        m = self.nout
        if m + n > len(self.out):
            raise OSError(28)           # ENOSPC: the test's sink is full
        o = self.out
        for i in range(n):
            o[m + i] = buf[i]
        self.nout = m + n
        return n

    def hexout(self):
        return bytes(self.out[:self.nout]).hex()


class Stdin(io.IOBase):
    """sys.stdin.buffer of a board: readinto(buf, n) returns what is there
    (at most n; 0 when nothing is), poll reports POLLIN when bytes wait."""

    def __init__(self, wire):
        self.w = wire

    def readinto(self, buf, n=-1):
        if n < 0:
            n = len(buf)
        return self.w.take(buf, n)

    def ioctl(self, req, arg):
        if req == _POLL:
            return arg & _POLL_RD if self.w.available() > 0 else 0
        return -_EINVAL


class Stdout(io.IOBase):
    def __init__(self, wire):
        self.w = wire

    def write(self, buf, n=-1):
        if n < 0:
            n = len(buf)
        return self.w.put(buf, n)

    def ioctl(self, req, arg):
        return -_EINVAL


class Serial:
    """CircuitPython usb_cdc.Serial: readinto(buf) takes no length argument
    (CircuitPython raises if given one) and reads at most len(buf)."""

    def __init__(self, wire):
        self.w = wire
        self.timeout = None
        self.write_timeout = None
        self.connected = True

    @property
    def in_waiting(self):
        return self.w.available()

    def readinto(self, buf, *nbytes):
        if nbytes:
            raise ValueError("length argument not allowed for this type")
        if self.timeout is None:
            raise RuntimeError("usb_cdc stand-in: a read with timeout None would block forever")
        return self.w.take(buf, len(buf))

    def write(self, buf, n=-1):
        if n < 0:
            n = len(buf)
        return self.w.put(buf, n)

    def reset_input_buffer(self):
        self.w.pos = self.w.limit


class FastPoll:
    """`select.poll()` stand-in for a `Stdin` (swap it in as StdioLink._poll).
    The unix port's real poll sleeps 1 ms per call on objects without a file
    descriptor, which a board's does not; this one answers at once (ipoll(0))
    or waits up to `timeout` ms, allocation-free (preallocated result lists)."""

    def __init__(self, stdin):
        self.w = stdin.w
        self.yes = [(stdin, _POLL_RD)]
        self.no = []

    def ipoll(self, timeout=-1, flags=0):
        if self.w.available() > 0:
            return self.yes
        if timeout == 0:
            return self.no
        import time
        t0 = time.ticks_ms()
        while timeout < 0 or time.ticks_diff(time.ticks_ms(), t0) < timeout:
            if self.w.available() > 0:
                return self.yes
        return self.no
