"""Framing of the board <-> desktop link: frame layout, constants, CRC-32 and
field helpers (what every side runs; `Encoder` and `Decoder` are in
`device.link.codec`, re-exported here; see `host.protocol` for the whole
protocol, payloads in `device.link.payloads`).

Frame (all multi-byte fields little-endian)::

    off  size  field
    0    2     sync word A5 5A
    2    1     protocol VERSION (bytes 0..7 keep this layout in every version)
    3    1     frame type (T_* board -> host, C_* host -> board)
    4    2     sequence number, per sender, +1 per frame, wraps at 65536
    6    2     payload length L (0..MAX_PAYLOAD bytes)
    8    L     payload
    8+L  4     CRC-32 (IEEE 802.3, the same as zlib.crc32) of bytes 2 .. 8+L-1

The CRC-32 (`device.crc`) is computed as two 16-bit halves, so every intermediate stays
below 2**16 (no long ints on a 32-bit board). Framing, CRC and the decoder's
resynchronisation allocate nothing (checked under `micropython.heap_lock`).
"""

from device.crc import crc32_into, crc32_into_py  # noqa: F401  (frames' CRC, re-exported)

VERSION = 2          # 2: signed ADC range in INFO (s32), boot error text, ENC_S16,
                     #    C_KEEPALIVE, lost windows + signal reason/channel in STATE
SYNC0 = 0xA5
SYNC1 = 0x5A
HEADER = 8
CRC_LEN = 4
OVERHEAD = HEADER + CRC_LEN        # bytes of framing per frame
MAX_PAYLOAD = 1024                 # bytes
SEQ_MOD = 1 << 16
INDEX_MASK = (1 << 30) - 1         # sample indices wrap at 2**30
_SAT = 0x3FFFFFFF                  # statistics counters saturate here (small ints)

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
C_KEEPALIVE = 0x16      # empty, no reply: the host is still there (streaming, HIL)
C_EMG_IN = 0x20         # HIL: sample payload the board uses instead of its ADC
C_FSR_IN = 0x21         # HIL: u8 R, R*u16 FSR counts the board uses instead of its ADC

TYPE_NAMES = {
    T_INFO: "INFO", T_SAMPLES: "SAMPLES", T_STATE: "STATE", T_ACK: "ACK",
    T_NAK: "NAK", T_ACTUATORS: "ACTUATORS", C_GET_INFO: "GET_INFO",
    C_START_STREAM: "START_STREAM", C_STOP_STREAM: "STOP_STREAM",
    C_SET_MODE: "SET_MODE", C_SIM_GESTURE: "SIM_GESTURE",
    C_LOAD_WEIGHTS: "LOAD_WEIGHTS", C_KEEPALIVE: "KEEPALIVE", C_EMG_IN: "EMG_IN", C_FSR_IN: "FSR_IN",
}

# START_STREAM flags (third payload byte); SF_STATE is also SET_MODE RUN's second byte
SF_STATE = 0x01     # send a T_STATE frame per classified window
SF_CLASSIFY = 0x02  # keep classifying while streaming (reported, never acted on)

# T_STATE flags (payload byte 8): bit0 hold, bit1 streaming, bit2 HIL, and
ST_STORE_FAULT = 0x08   # the last posture-store write failed (device.safety.posture)

# modes (C_SET_MODE, INFO)
MODE_IDLE = 0       # hand held still, nothing sent unprompted
MODE_RUN = 1        # normal prosthesis operation
MODE_STREAM = 2     # raw samples streamed, hand held still
MODE_HIL = 3        # EMG/FSR come from the link, actuator commands go back

# NAK error codes
ERR_VERSION = 1     # the frame's protocol version is not this side's VERSION
ERR_UNSUPPORTED = 2
ERR_BAD_ARG = 3
ERR_UNKNOWN = 4
ERR_MODE = 5
ERR_BOOT = 6        # the board could not start its application (INFO carries the error)
ERR_NAMES = {ERR_VERSION: "protocol version mismatch", ERR_UNSUPPORTED: "unsupported command",
             ERR_BAD_ARG: "bad argument", ERR_UNKNOWN: "unknown command",
             ERR_MODE: "not allowed in this mode",
             ERR_BOOT: "the board failed to start (see INFO error)"}

# INFO flags
IF_SIMULATED = 0x01     # follows C_SIM_GESTURE
IF_HIL = 0x02           # supports MODE_HIL
IF_CLASSIFY_STREAM = 0x04  # streams (has an ADC) and supports SF_CLASSIFY
IF_BOOT_ERROR = 0x08    # the application did not start: INFO's error says why

# sample encodings
ENC_12 = 12
ENC_16 = 16         # uint16 LE (ADC ranges within 0..65535)
ENC_S16 = 17        # int16 LE (signed ADC ranges, e.g. the 3DC layout -32768..32767)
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


def put_s32(b, off, v):
    """Store v (-2**30 <= v < 2**30) as 4 bytes, two's complement."""
    b[off] = v & 0xFF
    b[off + 1] = (v >> 8) & 0xFF
    b[off + 2] = (v >> 16) & 0xFF
    b[off + 3] = (v >> 24) & 0xFF


def get_s32(b, off):
    """Read a `put_s32` value (small ints only)."""
    v = b[off] | (b[off + 1] << 8) | (b[off + 2] << 16) | ((b[off + 3] & 0x3F) << 24)
    if b[off + 3] & 0x80:
        v = v - 0x20000000 - 0x20000000
    return v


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


from device.link.codec import Decoder, Encoder  # noqa: E402,F401  (needs the names above)
