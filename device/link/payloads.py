"""Payloads the board builds and reads: samples (T_SAMPLES, C_EMG_IN),
state, actuators, ACK/NAK, FSR counts, INFO (layouts in `host.protocol`).
Allocation-free except `info_payload` (built once at start-up)."""

from device.link.frames import (ENC_12, ENC_16, ENC_S16, INDEX_MASK, MAX_PAYLOAD, SAMPLE_HEADER,
                           S_CHANNELS, S_COUNT, S_ENC, VERSION, ProtocolError, put_s16,
                           put_s32, put_u16, put_u32)


# --- sample payloads ---

def samples_bytes(channels, n, enc):
    """Bytes of packed sample data (without the 7-byte sample header)."""
    k = channels * n
    if enc == ENC_12:
        return (3 * k + 1) >> 1
    return 2 * k            # ENC_16, ENC_S16


def max_samples(channels, enc, max_payload=MAX_PAYLOAD):
    """Largest N whose sample payload fits `max_payload` (capped at 255)."""
    n = 255
    while n > 1 and SAMPLE_HEADER + samples_bytes(channels, n, enc) > max_payload:
        n -= 1
    return n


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
    v = b[p] | (b[p + 1] << 8)
    if enc == ENC_S16 and v & 0x8000:
        v -= 0x10000
    return v


def check_samples(b, off, length, channels=0):
    """Validate a sample payload of `length` bytes at b[off]; returns N, or
    raises ProtocolError naming the field. `channels` > 0 also checks C."""
    if length < SAMPLE_HEADER:
        raise ProtocolError("sample payload of %d bytes is shorter than its %d-byte header"
                            % (length, SAMPLE_HEADER))
    c = b[off + S_CHANNELS]
    n = b[off + S_COUNT]
    enc = b[off + S_ENC]
    if enc != ENC_12 and enc != ENC_16 and enc != ENC_S16:
        raise ProtocolError("sample payload: encoding %d is not 12, 16 or 17 (signed 16)" % enc)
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


# --- payload builders shared by both sides ---

def _u16(v):
    return 0 if v < 0 else (65535 if v > 65535 else v)


def _s16(v):
    return -32768 if v < -32768 else (32767 if v > 32767 else v)


def _put16s(b, p, vals, signed):
    """Each of `vals` clamped to s16 (`signed`) or u16, 2 bytes each from b[p];
    returns the end."""
    for i in range(len(vals)):
        if signed:
            put_s16(b, p, _s16(vals[i]))
        else:
            put_u16(b, p, _u16(vals[i]))
        p += 2
    return p


def put_state(b, off, windows, decision, raw_class, confidence, flags,
              angles, duty, forces, faults, lost=0, signal_reason=0, bad_channel=-1):
    """T_STATE payload at b[off]; returns its length. `angles` (int16 each,
    deci-degrees), `duty` (0..65535) and `forces` (mN) are sequences, clamped
    to their field; flags: bit0 hold, bit1 streaming, bit2 HIL; `faults`
    u16 (saturating), `lost` u32 windows lost to overruns (< 2**30),
    `signal_reason` u8 (device.safety.quality REASON_* of the last signal fault,
    0 none) and `bad_channel` s8 (its channel, -1 none)."""
    put_u32(b, off, windows & INDEX_MASK)
    b[off + 4] = decision & 0xFF
    b[off + 5] = raw_class & 0xFF
    put_u16(b, off + 6, _u16(confidence))
    b[off + 8] = flags
    b[off + 9] = len(angles)
    p = _put16s(b, off + 10, angles, True)
    b[p] = len(duty)
    p = _put16s(b, p + 1, duty, False)
    b[p] = len(forces)
    p = _put16s(b, p + 1, forces, False)
    put_u16(b, p, _u16(faults))
    put_u32(b, p + 2, lost & INDEX_MASK)
    b[p + 6] = signal_reason & 0xFF
    b[p + 7] = bad_channel & 0xFF
    return p + 8 - off


def put_actuators(b, off, consumed, pulses, smask, duty, dmask):
    """T_ACTUATORS payload; returns its length. `pulses` (us) and `duty`
    (0..65535) are the last values commanded; bit i of `smask`/`dmask` says
    output i was commanded since the previous T_ACTUATORS."""
    put_u32(b, off, consumed & INDEX_MASK)
    b[off + 4] = len(pulses)
    b[off + 5] = smask
    p = _put16s(b, off + 6, pulses, False)
    b[p] = len(duty)
    b[p + 1] = dmask
    p = _put16s(b, p + 2, duty, False)
    return p - off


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


def put_counts(b, off, counts):
    """u8 R then R x u16 (C_FSR_IN); returns the length."""
    r = len(counts)
    b[off] = r
    for i in range(r):
        put_u16(b, off + 1 + 2 * i, counts[i])
    return 1 + 2 * r


def info_payload(channels, fs, adc_min, adc_max, servos, regions, mode, flags,
                 window, hop, firmware, class_names, error=""):
    """T_INFO payload as bytes (built on request; allocates). Layout:
    u8 VERSION, u8 channels, u16 fs, s32 adc_min, s32 adc_max, u8 servos,
    u8 regions, u8 mode, u8 flags, u16 window, u16 hop, u8 0, u8 len +
    firmware, u8 len + class names (comma-separated), u8 len + error text
    (empty unless IF_BOOT_ERROR)."""
    fw = firmware.encode() if isinstance(firmware, str) else bytes(firmware)
    names = ",".join(class_names).encode()
    err = error.encode() if isinstance(error, str) else bytes(error)
    if len(err) > 255:
        err = err[:255]
    if len(fw) > 255 or len(names) > 255:
        raise ValueError("firmware name or class names longer than 255 bytes")
    b = bytearray(22 + len(fw) + 1 + len(names) + 1 + len(err))
    b[0] = VERSION
    b[1] = channels
    put_u16(b, 2, fs)
    put_s32(b, 4, adc_min)
    put_s32(b, 8, adc_max)
    b[12] = servos
    b[13] = regions
    b[14] = mode
    b[15] = flags
    put_u16(b, 16, window)
    put_u16(b, 18, hop)
    b[20] = 0
    b[21] = len(fw)
    p = 22
    for i in range(len(fw)):
        b[p + i] = fw[i]
    p += len(fw)
    b[p] = len(names)
    for i in range(len(names)):
        b[p + 1 + i] = names[i]
    p += 1 + len(names)
    b[p] = len(err)
    for i in range(len(err)):
        b[p + 1 + i] = err[i]
    return bytes(b)
