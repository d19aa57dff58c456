"""`Encoder` and `Decoder` of the link's frames (layout and constants in
`device.link.frames`). Framing, CRC and the decoder's resynchronisation
allocate nothing."""

from device.link.frames import (BAD_VERSION, CRC_LEN, HEADER, MAX_PAYLOAD, NONE, OVERHEAD, SYNC0, SYNC1,
                                VERSION, _KNOWN, _SAT)
from device.crc import crc32_into


class Encoder:
    """Builds frames in one preallocated buffer. Write the payload into
    `buf[HEADER:]` (e.g. with put_u16 at `HEADER + k`), then `finish(type, L)`
    returns the frame length; the frame is `buf[:length]`."""

    def __init__(self, max_payload=MAX_PAYLOAD):
        self.max_payload = max_payload
        self.buf = bytearray(OVERHEAD + max_payload)
        self.seq = 0
        self.version = VERSION

    def finish(self, ftype, length):
        if length < 0 or length > self.max_payload:
            raise ValueError("payload of %d bytes exceeds %d" % (length, self.max_payload))
        b = self.buf
        b[0] = SYNC0
        b[1] = SYNC1
        b[2] = self.version
        b[3] = ftype
        s = self.seq
        b[4] = s & 0xFF
        b[5] = s >> 8
        b[6] = length & 0xFF
        b[7] = length >> 8
        end = HEADER + length
        crc32_into(b, 2, end, b, end)
        self.seq = (s + 1) & 0xFFFF
        return end + CRC_LEN

    def frame(self, ftype, payload=b""):
        """Copy `payload` in and finish (convenience; allocation-free when
        payload is a preallocated buffer)."""
        b = self.buf
        n = len(payload)
        if n > self.max_payload:
            raise ValueError("payload of %d bytes exceeds %d" % (n, self.max_payload))
        for i in range(n):
            b[HEADER + i] = payload[i]
        return self.finish(ftype, n)


class Decoder:
    """Incremental frame decoder over one preallocated buffer.

    Loop: `i = dec.feed(data, i, end)` copies bytes in (returns how far it got);
    `t = dec.poll()` returns a frame type, NONE (-1: needs more bytes) or
    BAD_VERSION (-2). After a frame, its payload is
    `dec.buf[dec.pos : dec.pos + dec.length]`, valid until the next feed/poll.
    `flush()` gives up on an incomplete candidate (end of input or a read
    timeout), so intact frames behind half a frame are still found.
    """

    def __init__(self, max_payload=MAX_PAYLOAD):
        self.max_payload = max_payload
        self.cap = OVERHEAD + max_payload
        self.buf = bytearray(self.cap)
        self._crc = bytearray(CRC_LEN)
        self.r = 0          # start of the current candidate
        self.n = 0          # bytes held
        self._ready = 0     # length of the frame handed out at r
        self.type = NONE
        self.seq = 0
        self.length = 0
        self.pos = 0
        self.version = VERSION
        self.peer_version = VERSION
        self.expect = -1
        # statistics (counts, saturating below 2**30)
        self.frames = 0         # good frames handed out
        self.lost = 0           # frames missing according to the sequence numbers
        self.dups = 0           # duplicate/stale frames dropped
        self.crc_errors = 0     # candidates whose CRC failed
        self.bad_headers = 0    # candidates with an impossible length or type
        self.skipped = 0        # bytes thrown away while resynchronising
        self.version_errors = 0

    def reset_seq(self):
        """Forget the expected sequence number (peer restarted)."""
        self.expect = -1

    def _consume(self):
        if self._ready:
            self.r += self._ready
            self._ready = 0
            self.type = NONE
        if self.r == self.n:
            self.r = 0
            self.n = 0

    def feed(self, data, start=0, end=-1):
        """Copy data[start:end] in as far as it fits; returns the index reached."""
        if end < 0:
            end = len(data)
        self._consume()
        b = self.buf
        n = self.n
        r = self.r
        if r and n + (end - start) > self.cap:
            m = n - r
            for i in range(m):
                b[i] = b[r + i]
            self.r = 0
            n = m
        cap = self.cap
        i = start
        while i < end and n < cap:
            b[n] = data[i]
            n += 1
            i += 1
        self.n = n
        return i

    def feed_one(self, v):
        """Add one byte; returns False if the buffer is full (poll first)."""
        self._consume()
        if self.n == self.cap:
            if not self.r:
                return False
            b = self.buf
            r = self.r
            m = self.n - r
            for i in range(m):
                b[i] = b[r + i]
            self.r = 0
            self.n = m
        self.buf[self.n] = v
        self.n += 1
        return True

    def need(self):
        """Bytes to read next to make progress without reading past the end
        of the current frame on a clean stream (>= 1)."""
        self._consume()
        avail = self.n - self.r
        if avail < HEADER:
            return HEADER - avail
        b = self.buf
        r = self.r
        length = b[r + 6] | (b[r + 7] << 8)
        d = OVERHEAD + length - avail
        return d if d > 0 else 1

    def flush(self):
        """Drop the first byte of an incomplete candidate so poll() rescans
        what follows it. Returns False when nothing is buffered."""
        self._consume()
        if self.n == self.r:
            return False
        self.r += 1
        if self.skipped < _SAT:
            self.skipped += 1
        return True

    def poll(self):
        self._consume()
        b = self.buf
        r = self.r
        n = self.n
        maxp = self.max_payload
        while True:
            avail = n - r
            if avail < 1:
                self.r = 0
                self.n = 0
                return NONE
            if b[r] != SYNC0:
                r += 1
                if self.skipped < _SAT:
                    self.skipped += 1
                continue
            if avail < 2:
                break
            if b[r + 1] != SYNC1:
                r += 1
                if self.skipped < _SAT:
                    self.skipped += 1
                continue
            if avail < HEADER:
                break
            length = b[r + 6] | (b[r + 7] << 8)
            if length > maxp:
                if self.bad_headers < _SAT:
                    self.bad_headers += 1
                r += 1
                if self.skipped < _SAT:
                    self.skipped += 1
                continue
            total = OVERHEAD + length
            if avail < total:
                break
            end = r + HEADER + length
            c = self._crc
            crc32_into(b, r + 2, end, c, 0)
            if c[0] != b[end] or c[1] != b[end + 1] or c[2] != b[end + 2] or c[3] != b[end + 3]:
                if self.crc_errors < _SAT:
                    self.crc_errors += 1
                r += 1
                if self.skipped < _SAT:
                    self.skipped += 1
                continue
            ver = b[r + 2]
            self.r = r
            self._ready = total
            self.pos = r + HEADER
            self.length = length
            self.seq = b[r + 4] | (b[r + 5] << 8)
            self.version = ver
            if ver != VERSION:
                if self.version_errors < _SAT:
                    self.version_errors += 1
                self.peer_version = ver
                self.type = b[r + 3]
                return BAD_VERSION
            t = b[r + 3]
            if not _KNOWN[t]:
                self._ready = 0
                if self.bad_headers < _SAT:
                    self.bad_headers += 1
                r += 1
                if self.skipped < _SAT:
                    self.skipped += 1
                continue
            s = self.seq
            if self.expect >= 0:
                d = (s - self.expect) & 0xFFFF
                if d >= 0x8000:
                    if self.dups < _SAT:
                        self.dups += 1
                    r += total
                    self._ready = 0
                    continue
                self.lost = self.lost + d if self.lost < _SAT - d else _SAT
            self.expect = (s + 1) & 0xFFFF
            if self.frames < _SAT:
                self.frames += 1
            self.type = t
            return t
        self.r = r
        return NONE
