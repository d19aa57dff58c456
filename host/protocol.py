"""Framed binary link between a board and the desktop (USB CDC, UART or a pipe).

The whole protocol in one name space for the desktop side (`trainer.link`,
`hal_sim.board_pty`, `hal_sim.bridge`): framing lives in `device.link.frames`,
the payloads a board builds and reads in `device.link.payloads` (a board imports
only those two), and the desktop-only parsers (`parse_*`) here, so the
format exists in one place. Runs unchanged on MicroPython and CPython.
Version 2: INFO carries a signed ADC range (s32) and a boot error text,
ENC_S16 for signed samples, C_KEEPALIVE, STATE ends with lost windows (u32),
the last signal fault's reason (u8) and channel (s8).
`Encoder` and `Decoder` work in
preallocated bytearrays; framing, CRC, sample packing and the decoder's
resynchronisation allocate nothing (checked under `micropython.heap_lock`).

Frame layout and CRC-32: `device.link.frames`. A CRC-valid frame whose version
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
    6  1  encoding: ENC_12 (12-bit packed), ENC_16 (uint16 LE) or ENC_S16 (int16 LE)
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
headroom: STATE frames at every window (50 bytes x 31.25/s = +1,563 B/s)
push it over the line, and a UART without flow control has no slack for
jitter. Use USB CDC or 921600 baud for full
rate. Fallback at 115200: START_STREAM with decim=2 (1000 Hz, 5,094 B/s, 44 %)
-- the recording then says fs=1000, which a 2000 Hz model will not accept.
"""

from device.link.frames import *      # noqa: F401,F403  (the whole protocol in one name space)
from device.link.payloads import *    # noqa: F401,F403
from device.link.frames import VERSION, OVERHEAD, SAMPLE_HEADER, T_ACK, T_NAK, TYPE_NAMES, ProtocolError
from device.link.frames import get_s8, get_s16, get_s32, get_u16, get_u32
from device.link.payloads import samples_bytes


def version_message(peer, side="peer"):
    return ("%s speaks myohand link protocol v%d, this side speaks v%d: "
            "update the firmware or the desktop tools so both match" % (side, peer, VERSION))



def stream_bytes_per_s(channels, fs, n, enc, decim=1):
    """Link load of streaming: bytes/s (rounded up) for `channels` x `fs` Hz
    sent `n` samples per T_SAMPLES frame, every `decim`-th sample."""
    per_frame = OVERHEAD + SAMPLE_HEADER + samples_bytes(channels, n, enc)
    rate = fs // decim
    return (rate * per_frame + n - 1) // n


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
        d["lost"] = get_u32(b, p + 2)
        d["signal_reason"] = b[p + 6]
        d["bad_channel"] = get_s8(b, p + 7)
        p += 8
    except IndexError:
        raise ProtocolError("STATE payload of %d bytes is truncated" % length)
    if p - off != length:
        raise ProtocolError("STATE payload is %d bytes, its fields need %d" % (length, p - off))
    d["hold"] = d["flags"] & 1
    d["store_fault"] = 1 if d["flags"] & ST_STORE_FAULT else 0
    return d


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


def parse_reply(t, p):
    """Desktop helper: T_ACK/T_NAK payload bytes -> (command, seq, value or
    error code, peer version or None)."""
    if t == T_ACK and len(p) == 7:
        return p[0], get_u16(p, 1), get_u32(p, 3), None
    if t == T_NAK and len(p) == 5:
        return p[0], get_u16(p, 1), p[3], p[4]
    raise ProtocolError("%s payload of %d bytes (expected %d)"
                        % (TYPE_NAMES.get(t, t), len(p), 7 if t == T_ACK else 5))


def parse_info(b, off, length):
    """Desktop helper: T_INFO payload -> dict (layout: `payloads.info_payload`)."""
    if length < 1:
        raise ProtocolError("INFO payload is empty")
    if b[off] != VERSION:
        return {"version": b[off]}          # the caller reports the version mismatch
    if length < 25:
        raise ProtocolError("INFO payload of %d bytes is shorter than 25" % length)
    d = {"version": b[off], "channels": b[off + 1], "fs": get_u16(b, off + 2),
         "adc_min": get_s32(b, off + 4), "adc_max": get_s32(b, off + 8),
         "servos": b[off + 12], "regions": b[off + 13], "mode": b[off + 14],
         "flags": b[off + 15], "window": get_u16(b, off + 16), "hop": get_u16(b, off + 18)}
    p = off + 22
    end = off + length
    nfw = b[off + 21]
    if p + nfw + 1 > end:
        raise ProtocolError("INFO payload truncated in the firmware name")
    d["firmware"] = bytes(b[p:p + nfw]).decode()
    p += nfw
    nn = b[p]
    if p + 1 + nn + 1 > end:
        raise ProtocolError("INFO payload truncated in the class names")
    names = bytes(b[p + 1:p + 1 + nn]).decode()
    d["class_names"] = tuple(names.split(",")) if names else ()
    p += 1 + nn
    ne = b[p]
    if p + 1 + ne != end:
        raise ProtocolError("INFO payload is %d bytes, its fields need %d" % (length, p + 1 + ne - off))
    d["error"] = bytes(b[p + 1:p + 1 + ne]).decode()
    return d
