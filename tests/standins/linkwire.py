"""The one fake link of the tests (CPython and MicroPython): an in-memory
serial line between a host and a board.

`Wire(clock=None, script=(), cap=1 << 18, keep=True)`: what the host sends,
optionally released by a clock: `script` is a list of (at, bytes) whose
bytes become readable once `clock()` (any int, e.g. ADC reads so far =
samples elapsed) reaches `at`, or one bytes-like (used as is, not copied:
readable at once, as is everything when `clock` is None). What the board
writes is kept in `out[:nout]` (`keep=False`: only counted in `nout`, in
`writes` calls). Reading and writing are allocation-free, so they run
under `micropython.heap_lock()`.

A Wire is itself a device link (`readinto(buf, n)`, `read_available(buf)`,
`write(buf, n)`, `close()`, `repl_escape`), and the host's side of one:
`feed(bytes)` / `send(type, payload)` add input (these allocate),
`output()`, `hexout()`, `frames()` (decoded, taken) and `clear()` the output.

Port-shaped fronts on one wire:
- `Stdin(wire)` / `Stdout(wire)`: io.IOBase streams like a MicroPython
  board's sys.stdin.buffer / sys.stdout.buffer (poll-able through `ioctl`),
  for `device.link.link_main.StdioLink(stdin=..., stdout=...)`;
- `Serial(wire)`: like CircuitPython's usb_cdc.Serial (readinto(buf) without
  a length, `timeout`, `write_timeout`, `in_waiting`, `connected`);
- `PySerial(wire)`: like the desktop's pyserial port, for
  `trainer.link.Link(ser=...)` (CPython only).
"""

import io
from array import array

_POLL = 3               # MP_STREAM_POLL
_POLL_RD = 0x0001
_EINVAL = 22
_EARLY = -(1 << 29)     # a script time before every clock reading
_LATE = (1 << 29)       # the clock reading of a Wire without a clock


class Wire:
    repl_escape = False

    def __init__(self, clock=None, script=(), cap=1 << 18, keep=True):
        if isinstance(script, (bytes, bytearray, memoryview)):
            self.data = script
            self.ats = array("i", [_EARLY])
            self.ends = array("i", [len(script)])
        else:
            data = bytearray()
            ats = []
            ends = []
            last = _EARLY
            for at, chunk in script:
                if at < last:
                    raise ValueError("Wire script: times must not decrease (%d after %d)" % (at, last))
                last = at
                data.extend(chunk)
                ats.append(at)
                ends.append(len(data))
            self.data = data
            self.ats = array("i", ats)
            self.ends = array("i", ends)
        self.k = 0              # script chunks released
        self.limit = 0          # bytes released
        self.pos = 0            # bytes read by the board
        self.keep = keep
        self.out = bytearray(cap if keep else 0)
        self.nout = 0           # bytes the board wrote
        self.writes = 0         # write calls
        self.clock = clock
        self.reads = 0          # readinto calls that returned bytes

    def available(self):
        c = _LATE if self.clock is None else self.clock()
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
        self.writes += 1
        if self.keep:
            if m + n > len(self.out):
                raise OSError(28)           # ENOSPC: the test's sink is full
            o = self.out
            for i in range(n):
                o[m + i] = buf[i]
        self.nout = m + n
        return n

    # --- the board's side: a device link ---

    def readinto(self, buf, n):
        return self.take(buf, n)

    def read_available(self, buf):
        return self.take(buf, len(buf))

    def write(self, buf, n):
        return self.put(buf, n)

    def close(self):
        pass

    # --- the host's side (these allocate) ---

    def feed(self, chunk):
        """The host sends `chunk`: readable with (or after) the script's last chunk."""
        if not isinstance(self.data, bytearray):
            self.data = bytearray(self.data)
        self.data.extend(chunk)
        self.ats.append(self.ats[len(self.ats) - 1] if len(self.ats) else _EARLY)
        self.ends.append(len(self.data))

    def send(self, t, payload=b""):
        """The host sends one frame of type `t` (device.link.frames)."""
        from device.link import frames
        enc = frames.Encoder()
        self.feed(enc.buf[:enc.frame(t, payload)])

    def output(self):
        return bytes(self.out[:self.nout])

    def hexout(self):
        return self.output().hex()

    def clear(self):
        """The host has taken what the board wrote."""
        self.nout = 0

    def frames(self):
        """The frames the board wrote, as (type, payload bytes); taken (`clear`)."""
        got = decode_frames(self.out, self.nout)
        self.clear()
        return got


def decode_frames(data, n=-1, dec=None, seq=False):
    """The frames in `data[:n]` (device.link.frames), as a list of (type, payload
    bytes), or with `seq` of (type, seq, payload bytes); through the Decoder
    `dec` if given (its counters then tell what it skipped)."""
    from device.link import frames
    if n < 0:
        n = len(data)
    if dec is None:
        dec = frames.Decoder()
    out = []
    i = 0
    while True:
        t = dec.poll()
        if t != frames.NONE:
            p = bytes(dec.buf[dec.pos:dec.pos + dec.length])
            out.append((t, dec.seq, p) if seq else (t, p))
            continue
        if i >= n:
            return out
        i = dec.feed(data, i, n)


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


class PySerial:
    """pyserial's Serial for `trainer.link.Link`: `read(n)` returns what is
    there (at most n, at most `chunk` when given: frames split across reads;
    with `fail_empty` an empty read raises serial.SerialException, a board
    that went away), `write` puts the desktop's bytes on the wire's output."""

    def __init__(self, wire, chunk=0, fail_empty=False):
        self.w = wire
        self.chunk = chunk
        self.fail_empty = fail_empty

    @property
    def in_waiting(self):
        return self.w.available()

    def read(self, n):
        a = self.w.available()
        if not a and self.fail_empty:
            import serial
            raise serial.SerialException("read failed: [Errno 5] Input/output error")
        k = min(n, a, self.chunk) if self.chunk else min(n, a)
        buf = bytearray(k)
        self.w.take(buf, k)
        return bytes(buf)

    def write(self, data):
        return self.w.put(data, len(data))

    def flush(self):
        pass

    def close(self):
        pass
