"""Framed binary link between a board and the desktop (USB CDC, UART or a pipe).

Written once here; the desktop side (`trainer.link`, `hal_sim.board_pty`,
`hal_sim.bridge`) imports this module, so the format exists in one place.
Runs unchanged on MicroPython and CPython. `Encoder` and `Decoder` work in
preallocated bytearrays; framing, CRC, sample packing and the decoder's
resynchronisation allocate nothing (checked under `micropython.heap_lock`).

Frame (all multi-byte fields little-endian)::

    off  size  field
    0    2     sync word A5 5A
    2    1     protocol VERSION (bytes 0..7 keep this layout in every version)
    3    1     frame type (T_* board -> host, C_* host -> board)
    4    2     sequence number, per sender, +1 per frame, wraps at 65536
    6    2     payload length L (0..MAX_PAYLOAD bytes)
    8    L     payload
    8+L  4     CRC-32 (IEEE 802.3, the same as zlib.crc32) of bytes 2 .. 8+L-1

The CRC-32 is computed as two 16-bit halves, so every intermediate stays
below 2**16 (no long ints on a 32-bit board). A CRC-valid frame whose version
byte differs from VERSION is refused: `Decoder.poll()` returns BAD_VERSION and
sets `peer_version`; the desktop raises `VersionError`, a board answers NAK
ERR_VERSION (carrying its own version in the header).

Decoder guarantees: a frame is only handed out when its CRC, length and type
check; after garbage, lost bytes or half a frame it rescans from the byte after
the failed sync word, so every intact frame after the damage is found; a
sequence number that jumps forward counts the skipped frames in `lost`; one
that goes backwards (a duplicate) is dropped and counted in `dups`. Nothing is
filled in. Sample frames also carry the index of their first sample, so lost
samples are counted exactly (`sample_gap`).

Sample payload (T_SAMPLES board -> host, C_EMG_IN host -> board)::

    0  4  index of the first sample (samples since streaming started, mod 2**30)
    4  1  channels C
    5  1  samples N
    6  1  encoding: ENC_12 (12-bit packed) or ENC_16 (uint16 LE)
    7  .  C*N raw ADC counts, sample-major (s0c0 s0c1 s0c2 s1c0 ...);
          ENC_12 packs value pairs j, j+1 into 3 bytes:
          b0 = v_j & 0xFF, b1 = (v_j >> 8) | (v_j+1 & 0x0F) << 4, b2 = v_j+1 >> 4

Bandwidth (3 channels x 2000 Hz x 12 bit; 12 bytes framing + 7 bytes sample
header per packet of N samples; bytes/s = 2000 * (4.5 + 19 / N)):

    N samples/packet      8       16      32      64
    bytes/s (ENC_12)   13,750  11,375  10,188   9,594
    bytes/s (ENC_16)   16,750  14,375  13,188  12,594

    link (8N1 = 10 bits/byte)    capacity B/s   ENC_12, N=32
    UART 115200 baud             11,520         88 % of the line
    UART 921600 baud             92,160         11 %
    USB CDC full speed (12 Mbit) ~1,000,000 practical   ~1 %

115200 baud carries full rate only packed and with N >= 32, with ~12 %
headroom: STATE frames at every window (46 bytes x 31.25/s = +1,438 B/s)
push it over the line, and a UART without flow control has no slack for
jitter. Use USB CDC or 921600 baud for full
rate. Fallback at 115200: START_STREAM with decim=2 (1000 Hz, 5,094 B/s, 44 %)
-- the recording then says fs=1000, which a 2000 Hz model will not accept.
"""

from array import array

VERSION = 1
SYNC0 = 0xA5
SYNC1 = 0x5A
HEADER = 8
CRC_LEN = 4
OVERHEAD = HEADER + CRC_LEN        # bytes of framing per frame
MAX_PAYLOAD = 1024                 # bytes
SEQ_MOD = 1 << 16
INDEX_MASK = (1 << 30) - 1         # sample indices wrap at 2**30

# --- frame types, board -> host ---
T_INFO = 0x01       # reply to C_GET_INFO (see `info_payload`)
T_SAMPLES = 0x02    # raw EMG samples (sample payload)
T_STATE = 0x03      # per-window decision/actuator state (see `put_state`)
T_ACK = 0x04        # u8 command type, u16 command seq, u32 value
T_NAK = 0x05        # u8 command type, u16 command seq, u8 error, u8 version
T_ACTUATORS = 0x06  # HIL: u32 samples consumed, u8 S, u8 mask, S*u16 pulse_us, u8 R, u8 mask, R*u16 duty

# --- commands, host -> board ---
C_GET_INFO = 0x10       # empty
C_START_STREAM = 0x11   # u8 samples/packet (0: default), u8 decim (0,1: full rate), u8 flags
C_STOP_STREAM = 0x12    # empty
C_SET_MODE = 0x13       # u8 MODE_*
C_SIM_GESTURE = 0x14    # ASCII gesture name; only a simulated board acts on it, a real board ignores it
C_LOAD_WEIGHTS = 0x15   # not supported by this firmware: NAK ERR_UNSUPPORTED
C_EMG_IN = 0x20         # HIL: sample payload the board uses instead of its ADC
C_FSR_IN = 0x21         # HIL: u8 R, R*u16 FSR counts the board uses instead of its ADC

TYPE_NAMES = {
    T_INFO: "INFO", T_SAMPLES: "SAMPLES", T_STATE: "STATE", T_ACK: "ACK",
    T_NAK: "NAK", T_ACTUATORS: "ACTUATORS", C_GET_INFO: "GET_INFO",
    C_START_STREAM: "START_STREAM", C_STOP_STREAM: "STOP_STREAM",
    C_SET_MODE: "SET_MODE", C_SIM_GESTURE: "SIM_GESTURE",
    C_LOAD_WEIGHTS: "LOAD_WEIGHTS", C_EMG_IN: "EMG_IN", C_FSR_IN: "FSR_IN",
}

# START_STREAM flags (third payload byte); SF_STATE is also SET_MODE RUN's second byte
SF_STATE = 0x01     # send a T_STATE frame per classified window
SF_CLASSIFY = 0x02  # keep classifying while streaming (reported, never acted on)

# modes (C_SET_MODE, INFO)
MODE_IDLE = 0       # hand held still, nothing sent unprompted
MODE_RUN = 1        # normal prosthesis operation
MODE_STREAM = 2     # raw samples streamed, hand held still
MODE_HIL = 3        # EMG/FSR come from the link, actuator commands go back

# NAK error codes
ERR_VERSION = 1
ERR_UNSUPPORTED = 2
ERR_BAD_ARG = 3
ERR_UNKNOWN = 4
ERR_MODE = 5
ERR_NAMES = {ERR_VERSION: "protocol version mismatch", ERR_UNSUPPORTED: "unsupported command",
             ERR_BAD_ARG: "bad argument", ERR_UNKNOWN: "unknown command",
             ERR_MODE: "not allowed in this mode"}

# INFO flags
IF_SIMULATED = 0x01     # follows C_SIM_GESTURE
IF_HIL = 0x02           # supports MODE_HIL
IF_CLASSIFY_STREAM = 0x04  # streams (has an ADC) and supports SF_CLASSIFY

# sample encodings
ENC_12 = 12
ENC_16 = 16
SAMPLE_HEADER = 7
# field offsets: in a frame (H_*) and in a sample payload (S_*)
H_TYPE = 3
S_CHANNELS = 4
S_COUNT = 5
S_ENC = 6

# poll() results other than a frame type
NONE = -1
BAD_VERSION = -2

_KNOWN = bytearray(256)
for _t in TYPE_NAMES:
    _KNOWN[_t] = 1


class ProtocolError(Exception):
    """A frame or payload that breaks the protocol (names what and where)."""


class VersionError(ProtocolError):
    """The peer speaks another protocol version."""


def version_message(peer, side="peer"):
    return ("%s speaks myohand link protocol v%d, this side speaks v%d: "
            "update the firmware or the desktop tools so both match" % (side, peer, VERSION))


# --- CRC-32 (reflected poly 0xEDB88320) as two 16-bit halves ---

def _make_tables():
    tl = array("H", bytes(512))
    th = array("H", bytes(512))
    for i in range(256):
        lo = i
        hi = 0
        for _ in range(8):
            if lo & 1:
                lo = ((lo >> 1) | ((hi & 1) << 15)) ^ 0x8320
                hi = (hi >> 1) ^ 0xEDB8
            else:
                lo = (lo >> 1) | ((hi & 1) << 15)
                hi >>= 1
        tl[i] = lo
        th[i] = hi
    return tl, th


_TL, _TH = _make_tables()


def crc32_into_py(buf, start, end, dst, off):
    """CRC-32 of buf[start:end] written little-endian to dst[off:off+4]
    (pure Python, 16-bit intermediates, allocation-free)."""
    lo = 0xFFFF
    hi = 0xFFFF
    tl = _TL
    th = _TH
    for i in range(start, end):
        x = (lo ^ buf[i]) & 0xFF
        lo = ((lo >> 8) | ((hi & 0xFF) << 8)) ^ tl[x]
        hi = (hi >> 8) ^ th[x]
    lo ^= 0xFFFF
    hi ^= 0xFFFF
    dst[off] = lo & 0xFF
    dst[off + 1] = lo >> 8
    dst[off + 2] = hi & 0xFF
    dst[off + 3] = hi >> 8


crc32_into = crc32_into_py
try:
    import sys as _sys
    if _sys.implementation.name == "cpython":
        import zlib as _zlib

        def crc32_into(buf, start, end, dst, off):
            """Same as `crc32_into_py` (zlib on the desktop, identical bytes)."""
            c = _zlib.crc32(memoryview(buf)[start:end])
            dst[off] = c & 0xFF
            dst[off + 1] = (c >> 8) & 0xFF
            dst[off + 2] = (c >> 16) & 0xFF
            dst[off + 3] = c >> 24
except ImportError:
    pass


# --- little-endian field helpers (values < 2**30) ---

def put_u16(b, off, v):
    b[off] = v & 0xFF
    b[off + 1] = (v >> 8) & 0xFF


def put_s16(b, off, v):
    if v < 0:
        v += 0x10000
    b[off] = v & 0xFF
    b[off + 1] = (v >> 8) & 0xFF


def put_u32(b, off, v):
    """Store v (0 <= v < 2**30) as 4 bytes."""
    b[off] = v & 0xFF
    b[off + 1] = (v >> 8) & 0xFF
    b[off + 2] = (v >> 16) & 0xFF
    b[off + 3] = (v >> 24) & 0xFF


def get_u16(b, off):
    return b[off] | (b[off + 1] << 8)


def get_s16(b, off):
    v = b[off] | (b[off + 1] << 8)
    if v & 0x8000:
        v -= 0x10000
    return v


def get_s8(b, off):
    v = b[off]
    if v & 0x80:
        v -= 0x100
    return v


def get_u32(b, off):
    """Read 4 bytes; the top two bits are dropped so the value stays a small int."""
    return b[off] | (b[off + 1] << 8) | (b[off + 2] << 16) | ((b[off + 3] & 0x3F) << 24)


# --- sample payloads ---

def samples_bytes(channels, n, enc):
    """Bytes of packed sample data (without the 7-byte sample header)."""
    k = channels * n
    if enc == ENC_12:
        return (3 * k + 1) >> 1
    return 2 * k


def max_samples(channels, enc, max_payload=MAX_PAYLOAD):
    """Largest N whose sample payload fits `max_payload` (capped at 255)."""
    n = 255
    while n > 1 and SAMPLE_HEADER + samples_bytes(channels, n, enc) > max_payload:
        n -= 1
    return n


def stream_bytes_per_s(channels, fs, n, enc, decim=1):
    """Link load of streaming: bytes/s (rounded up) for `channels` x `fs` Hz
    sent `n` samples per T_SAMPLES frame, every `decim`-th sample."""
    per_frame = OVERHEAD + SAMPLE_HEADER + samples_bytes(channels, n, enc)
    rate = fs // decim
    return (rate * per_frame + n - 1) // n


def put_samples_header(b, off, index, channels, n, enc):
    """Write the 7-byte sample header at b[off]; returns the payload length."""
    put_u32(b, off, index & INDEX_MASK)
    b[off + S_CHANNELS] = channels
    b[off + S_COUNT] = n
    b[off + S_ENC] = enc
    return SAMPLE_HEADER + samples_bytes(channels, n, enc)


def put_value(b, off, j, v, enc):
    """Store value j (0-based, sample-major) of the data starting at b[off].
    ENC_12 values must be written in increasing j (pairs share a byte)."""
    if enc == ENC_12:
        p = off + ((3 * j) >> 1)
        if j & 1:
            b[p] = (b[p] & 0x0F) | ((v & 0x0F) << 4)
            b[p + 1] = (v >> 4) & 0xFF
        else:
            b[p] = v & 0xFF
            b[p + 1] = (v >> 8) & 0x0F
    else:
        p = off + 2 * j
        b[p] = v & 0xFF
        b[p + 1] = (v >> 8) & 0xFF


def get_value(b, off, j, enc):
    """Value j of the sample data starting at b[off] (counts)."""
    if enc == ENC_12:
        p = off + ((3 * j) >> 1)
        if j & 1:
            return (b[p] >> 4) | (b[p + 1] << 4)
        return b[p] | ((b[p + 1] & 0x0F) << 8)
    p = off + 2 * j
    return b[p] | (b[p + 1] << 8)


def check_samples(b, off, length, channels=0):
    """Validate a sample payload of `length` bytes at b[off]; returns N, or
    raises ProtocolError naming the field. `channels` > 0 also checks C."""
    if length < SAMPLE_HEADER:
        raise ProtocolError("sample payload of %d bytes is shorter than its %d-byte header"
                            % (length, SAMPLE_HEADER))
    c = b[off + S_CHANNELS]
    n = b[off + S_COUNT]
    enc = b[off + S_ENC]
    if enc != ENC_12 and enc != ENC_16:
        raise ProtocolError("sample payload: encoding %d is neither 12 nor 16" % enc)
    if c == 0:
        raise ProtocolError("sample payload: 0 channels")
    if channels and c != channels:
        raise ProtocolError("sample payload: %d channels, expected %d" % (c, channels))
    if SAMPLE_HEADER + samples_bytes(c, n, enc) != length:
        raise ProtocolError("sample payload: %d channels x %d samples (enc %d) need %d bytes, frame has %d"
                            % (c, n, enc, SAMPLE_HEADER + samples_bytes(c, n, enc), length))
    return n


def sample_gap(index, expect):
    """Samples missing between the expected index and the one received
    (0: contiguous; negative: index went backwards). Both mod 2**30."""
    d = (index - expect) & INDEX_MASK
    if d >= (1 << 29):
        d -= 1 << 30
    return d


# --- framing ---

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
        # statistics (counts)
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
                self.skipped += 1
                continue
            if avail < 2:
                break
            if b[r + 1] != SYNC1:
                r += 1
                self.skipped += 1
                continue
            if avail < HEADER:
                break
            length = b[r + 6] | (b[r + 7] << 8)
            if length > maxp:
                self.bad_headers += 1
                r += 1
                self.skipped += 1
                continue
            total = OVERHEAD + length
            if avail < total:
                break
            end = r + HEADER + length
            c = self._crc
            crc32_into(b, r + 2, end, c, 0)
            if c[0] != b[end] or c[1] != b[end + 1] or c[2] != b[end + 2] or c[3] != b[end + 3]:
                self.crc_errors += 1
                r += 1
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
                self.version_errors += 1
                self.peer_version = ver
                self.type = b[r + 3]
                return BAD_VERSION
            t = b[r + 3]
            if not _KNOWN[t]:
                self._ready = 0
                self.bad_headers += 1
                r += 1
                self.skipped += 1
                continue
            s = self.seq
            if self.expect >= 0:
                d = (s - self.expect) & 0xFFFF
                if d >= 0x8000:
                    self.dups += 1
                    r += total
                    self._ready = 0
                    continue
                self.lost += d
            self.expect = (s + 1) & 0xFFFF
            self.frames += 1
            self.type = t
            return t
        self.r = r
        return NONE


# --- payload builders shared by both sides ---

def _u16(v):
    return 0 if v < 0 else (65535 if v > 65535 else v)


def _s16(v):
    return -32768 if v < -32768 else (32767 if v > 32767 else v)


def put_state(b, off, windows, decision, raw_class, confidence, flags,
              angles, duty, forces, faults, signal_reason=0, bad_channel=-1):
    """T_STATE payload at b[off]; returns its length. `angles` (int16 each,
    deci-degrees), `duty` (0..65535) and `forces` (mN) are sequences, clamped
    to their field; flags: bit0 hold, bit1 streaming, bit2 HIL. Last two
    bytes (signal quality, issue 11): `signal_reason` (u8, device.quality
    REASON_* of the last signal fault, 0 none) and `bad_channel` (s8, -1 none)."""
    put_u32(b, off, windows & INDEX_MASK)
    b[off + 4] = decision & 0xFF
    b[off + 5] = raw_class & 0xFF
    put_u16(b, off + 6, _u16(confidence))
    b[off + 8] = flags
    s = len(angles)
    b[off + 9] = s
    p = off + 10
    for i in range(s):
        put_s16(b, p, _s16(angles[i]))
        p += 2
    r = len(duty)
    b[p] = r
    p += 1
    for i in range(r):
        put_u16(b, p, _u16(duty[i]))
        p += 2
    rf = len(forces)
    b[p] = rf
    p += 1
    for i in range(rf):
        put_u16(b, p, _u16(forces[i]))
        p += 2
    put_u16(b, p, _u16(faults))
    b[p + 2] = signal_reason & 0xFF
    b[p + 3] = bad_channel & 0xFF
    return p + 4 - off


def parse_state(b, off, length):
    """Desktop helper: T_STATE payload -> dict (allocates)."""
    try:
        d = {"windows": get_u32(b, off), "decision": get_s8(b, off + 4),
             "raw_class": get_s8(b, off + 5), "confidence": get_u16(b, off + 6),
             "flags": b[off + 8]}
        s = b[off + 9]
        p = off + 10
        d["angles"] = [get_s16(b, p + 2 * i) for i in range(s)]
        p += 2 * s
        r = b[p]
        p += 1
        d["duty"] = [get_u16(b, p + 2 * i) for i in range(r)]
        p += 2 * r
        rf = b[p]
        p += 1
        d["forces"] = [get_u16(b, p + 2 * i) for i in range(rf)]
        p += 2 * rf
        d["faults"] = get_u16(b, p)
        d["signal_reason"] = b[p + 2]
        d["bad_channel"] = get_s8(b, p + 3)
        p += 4
    except IndexError:
        raise ProtocolError("STATE payload of %d bytes is truncated" % length)
    if p - off != length:
        raise ProtocolError("STATE payload is %d bytes, its fields need %d" % (length, p - off))
    d["hold"] = d["flags"] & 1
    return d


def put_actuators(b, off, consumed, pulses, smask, duty, dmask):
    """T_ACTUATORS payload; returns its length. `pulses` (us) and `duty`
    (0..65535) are the last values commanded; bit i of `smask`/`dmask` says
    output i was commanded since the previous T_ACTUATORS."""
    put_u32(b, off, consumed & INDEX_MASK)
    s = len(pulses)
    b[off + 4] = s
    b[off + 5] = smask
    p = off + 6
    for i in range(s):
        put_u16(b, p, _u16(pulses[i]))
        p += 2
    r = len(duty)
    b[p] = r
    b[p + 1] = dmask
    p += 2
    for i in range(r):
        put_u16(b, p, _u16(duty[i]))
        p += 2
    return p - off


def parse_actuators(b, off, length):
    """Desktop helper: T_ACTUATORS payload -> (consumed, {servo: pulse_us},
    {region: duty}) holding only the outputs commanded since the last one."""
    try:
        consumed = get_u32(b, off)
        s = b[off + 4]
        smask = b[off + 5]
        p = off + 6
        pulses = {}
        for i in range(s):
            if smask >> i & 1:
                pulses[i] = get_u16(b, p)
            p += 2
        r = b[p]
        dmask = b[p + 1]
        p += 2
        duty = {}
        for i in range(r):
            if dmask >> i & 1:
                duty[i] = get_u16(b, p)
            p += 2
    except IndexError:
        raise ProtocolError("ACTUATORS payload of %d bytes is truncated" % length)
    if p - off != length:
        raise ProtocolError("ACTUATORS payload is %d bytes, its fields need %d" % (length, p - off))
    return consumed, pulses, duty


def put_ack(b, off, cmd, seq, value=0):
    """T_ACK payload (u8 command, u16 its seq, u32 value); returns 7."""
    b[off] = cmd
    put_u16(b, off + 1, seq)
    put_u32(b, off + 3, value)
    return 7


def put_nak(b, off, cmd, seq, err):
    """T_NAK payload (u8 command, u16 its seq, u8 ERR_*, u8 our VERSION); returns 5."""
    b[off] = cmd
    put_u16(b, off + 1, seq)
    b[off + 3] = err
    b[off + 4] = VERSION
    return 5


def parse_reply(t, p):
    """Desktop helper: T_ACK/T_NAK payload bytes -> (command, seq, value or
    error code, peer version or None)."""
    if t == T_ACK and len(p) == 7:
        return p[0], get_u16(p, 1), get_u32(p, 3), None
    if t == T_NAK and len(p) == 5:
        return p[0], get_u16(p, 1), p[3], p[4]
    raise ProtocolError("%s payload of %d bytes (expected %d)"
                        % (TYPE_NAMES.get(t, t), len(p), 7 if t == T_ACK else 5))


def put_counts(b, off, counts):
    """u8 R then R x u16 (C_FSR_IN); returns the length."""
    r = len(counts)
    b[off] = r
    for i in range(r):
        put_u16(b, off + 1 + 2 * i, counts[i])
    return 1 + 2 * r


def info_payload(channels, fs, adc_min, adc_max, servos, regions, mode, flags,
                 window, hop, firmware, class_names):
    """T_INFO payload as bytes (built once at start-up)."""
    fw = firmware.encode() if isinstance(firmware, str) else bytes(firmware)
    names = ",".join(class_names).encode()
    if len(fw) > 255 or len(names) > 255:
        raise ValueError("firmware name or class names longer than 255 bytes")
    b = bytearray(18 + len(fw) + 1 + len(names))
    b[0] = VERSION
    b[1] = channels
    put_u16(b, 2, fs)
    put_u16(b, 4, adc_min)
    put_u16(b, 6, adc_max)
    b[8] = servos
    b[9] = regions
    b[10] = mode
    b[11] = flags
    put_u16(b, 12, window)
    put_u16(b, 14, hop)
    b[16] = 0
    b[17] = len(fw)
    for i in range(len(fw)):
        b[18 + i] = fw[i]
    p = 18 + len(fw)
    b[p] = len(names)
    for i in range(len(names)):
        b[p + 1 + i] = names[i]
    return bytes(b)


def parse_info(b, off, length):
    """Desktop helper: T_INFO payload -> dict."""
    if length < 19:
        raise ProtocolError("INFO payload of %d bytes is shorter than 19" % length)
    d = {"version": b[off], "channels": b[off + 1], "fs": get_u16(b, off + 2),
         "adc_min": get_u16(b, off + 4), "adc_max": get_u16(b, off + 6),
         "servos": b[off + 8], "regions": b[off + 9], "mode": b[off + 10],
         "flags": b[off + 11], "window": get_u16(b, off + 12), "hop": get_u16(b, off + 14)}
    nfw = b[off + 17]
    p = off + 18
    if 18 + nfw + 1 > length:
        raise ProtocolError("INFO payload truncated in the firmware name")
    d["firmware"] = bytes(b[p:p + nfw]).decode()
    p += nfw
    nn = b[p]
    if 18 + nfw + 1 + nn != length:
        raise ProtocolError("INFO payload is %d bytes, its fields need %d" % (length, 19 + nfw + nn))
    names = bytes(b[p + 1:p + 1 + nn]).decode()
    d["class_names"] = tuple(names.split(",")) if names else ()
    return d
