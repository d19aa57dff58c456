"""Link protocol (host/protocol.py): framing, CRC, resynchronisation, gap
counting, version refusal; allocation-free and byte-identical under MicroPython."""

import os
import random
import zlib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from host import protocol as P
from mpy import run_micropython

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
FRAME_TYPES = sorted(P.TYPE_NAMES)


def encode(frames, seq0=0, version=P.VERSION):
    """frames: list of (type, payload bytes) -> list of (seq, type, payload, wire bytes)."""
    enc = P.Encoder()
    enc.seq = seq0
    enc.version = version
    out = []
    for t, payload in frames:
        seq = enc.seq
        n = enc.frame(t, payload)
        out.append((seq, t, bytes(payload), bytes(enc.buf[:n])))
    return out


def decode_all(data, chunks=None, dec=None):
    """Feed `data` in chunks (list of sizes, cycled), poll everything, flush at the
    end; returns (decoder, list of (seq, type, payload, version-result))."""
    dec = dec or P.Decoder()
    got = []
    i = 0
    k = 0
    while True:
        while True:
            t = dec.poll()
            if t == P.NONE:
                break
            got.append((dec.seq, dec.type, bytes(dec.buf[dec.pos:dec.pos + dec.length]), t))
        if i >= len(data):
            if not dec.flush():
                break
            continue
        size = chunks[k % len(chunks)] if chunks else len(data)
        k += 1
        i = dec.feed(data, i, min(len(data), i + size))
    return dec, got


frames_st = st.lists(st.tuples(st.sampled_from(FRAME_TYPES), st.binary(max_size=80)),
                     min_size=1, max_size=25)
chunks_st = st.lists(st.integers(1, 300), min_size=1, max_size=8)


@given(st.binary(max_size=600))
@settings(deadline=None)
def test_crc32_matches_zlib(data):
    out = bytearray(4)
    P.crc32_into_py(data, 0, len(data), out, 0)
    assert bytes(out) == zlib.crc32(data).to_bytes(4, "little")
    out2 = bytearray(6)
    P.crc32_into(data, 0, len(data), out2, 2)
    assert out2[2:] == out


@FUZZ
@given(frames_st, chunks_st, st.integers(0, 65535))
def test_clean_stream_round_trips(frames, chunks, seq0):
    sent = encode(frames, seq0)
    dec, got = decode_all(b"".join(w for *_, w in sent), chunks)
    assert [(s, t, p) for s, t, p, _ in got] == [(s, t, p) for s, t, p, _ in sent]
    assert (dec.frames, dec.lost, dec.dups, dec.crc_errors, dec.skipped) == (len(sent), 0, 0, 0, 0)


@FUZZ
@given(st.binary(max_size=3000), chunks_st)
def test_random_bytes_never_yield_a_frame(data, chunks):
    dec, got = decode_all(data, chunks)
    assert got == []
    assert dec.skipped == len(data)


@st.composite
def damaged_streams(draw):
    """A sent frame sequence and the byte stream after damage, plus the oracle."""
    frames = draw(frames_st)
    seq0 = draw(st.integers(0, 65535))
    sent = encode(frames, seq0)
    stream = bytearray()
    order = []              # (seq, None) expected out; (seq, start, wire) truncated
    dups = 0
    for seq, t, payload, wire in sent:
        if draw(st.booleans()):
            stream += draw(st.binary(max_size=40))          # garbage between frames
        op = draw(st.sampled_from(["keep", "keep", "drop", "truncate", "corrupt", "dup"]))
        if op == "keep":
            stream += wire
            order.append((seq, None))
        elif op == "truncate":
            order.append((seq, len(stream), wire))
            stream += wire[:draw(st.integers(1, len(wire) - 1))]
        elif op == "corrupt":
            pos = draw(st.integers(0, len(wire) - 1))
            bad = bytearray(wire)
            bad[pos] ^= draw(st.integers(1, 255))
            stream += bad
        elif op == "dup":
            stream += wire + wire
            order.append((seq, None))
            dups += 1
    # a truncated frame whose missing tail the next bytes happen to supply is intact
    # again (e.g. its last CRC byte 0xA5 = the next frame's first sync byte)
    yielded = [o[0] for o in order if len(o) == 2 or stream[o[1]:o[1] + len(o[2])] == o[2]]
    return sent, bytes(stream), yielded, dups


@FUZZ
@given(damaged_streams(), chunks_st)
def test_damaged_stream_resyncs_and_counts_gaps(case, chunks):
    sent, stream, expect_seqs, expect_dups = case
    by_seq = {s: (t, p) for s, t, p, _ in sent}
    dec, got = decode_all(stream, chunks)
    # nothing corrupted comes out: every frame is byte-identical to one that was sent
    for s, t, p, res in got:
        assert res == t and by_seq[s] == (t, p)
    # every intact frame is found again (resynchronisation), in order, no duplicate
    assert [s for s, *_ in got] == expect_seqs
    assert dec.dups == expect_dups
    # gaps: frames missing between the first and last frame received
    if expect_seqs:
        span = (expect_seqs[-1] - expect_seqs[0]) % 65536 + 1
        assert dec.lost == span - len(expect_seqs)
    assert dec.frames == len(expect_seqs)


def test_corrupted_frame_between_good_ones_is_counted_not_yielded():
    sent = encode([(P.T_STATE, b"abc"), (P.T_STATE, b"defg"), (P.T_STATE, b"hi")])
    bad = bytearray(sent[1][3])
    bad[9] ^= 0x10
    dec, got = decode_all(sent[0][3] + bytes(bad) + sent[2][3])
    assert [p for _, _, p, _ in got] == [b"abc", b"hi"]
    assert (dec.lost, dec.crc_errors) == (1, 1)


def test_half_frame_at_the_end_waits_then_flush_gives_up():
    sent = encode([(P.T_SAMPLES, b"x" * 20), (P.T_SAMPLES, b"y" * 20)])
    dec = P.Decoder()
    dec.feed(sent[0][3] + sent[1][3][:10])
    assert dec.poll() == P.T_SAMPLES
    assert dec.poll() == P.NONE
    assert dec.need() == len(sent[1][3]) - 10    # exactly the rest of the frame
    dec.feed(sent[1][3][10:])
    assert dec.poll() == P.T_SAMPLES and dec.lost == 0


def test_oversized_length_and_unknown_type_are_rejected():
    enc = P.Encoder()
    n = enc.frame(0x7E, b"zz")                   # CRC-valid but no such type
    dec, got = decode_all(bytes(enc.buf[:n]) + b"\xa5\x5a\x01\x02\x00\x00\xff\xff")
    assert got == [] and dec.bad_headers == 2


def test_version_mismatch_is_refused_with_a_clear_error():
    sent = encode([(P.T_INFO, b"hello")], version=P.VERSION + 1)
    dec = P.Decoder()
    dec.feed(sent[0][3])
    assert dec.poll() == P.BAD_VERSION
    assert dec.peer_version == P.VERSION + 1 and dec.frames == 0 and dec.version_errors == 1
    msg = P.version_message(dec.peer_version, "board")
    assert "v%d" % (P.VERSION + 1) in msg and "v%d" % P.VERSION in msg


@given(st.sampled_from([P.ENC_12, P.ENC_16]), st.integers(1, 16), st.integers(1, 40),
       st.randoms(use_true_random=False))
@settings(deadline=None)
def test_sample_payload_round_trip(enc_kind, channels, n, rnd):
    top = 4095 if enc_kind == P.ENC_12 else 65535
    if P.SAMPLE_HEADER + P.samples_bytes(channels, n, enc_kind) > P.MAX_PAYLOAD:
        return
    vals = [rnd.randint(0, top) for _ in range(channels * n)]
    enc = P.Encoder()
    off = P.HEADER
    length = P.put_samples_header(enc.buf, off, 123456, channels, n, enc_kind)
    for j, v in enumerate(vals):
        P.put_value(enc.buf, off + P.SAMPLE_HEADER, j, v, enc_kind)
    total = enc.finish(P.T_SAMPLES, length)
    assert total == P.OVERHEAD + P.SAMPLE_HEADER + P.samples_bytes(channels, n, enc_kind)
    dec = P.Decoder()
    dec.feed(enc.buf, 0, total)
    assert dec.poll() == P.T_SAMPLES
    assert P.check_samples(dec.buf, dec.pos, dec.length, channels) == n
    assert P.get_u32(dec.buf, dec.pos) == 123456
    data = dec.pos + P.SAMPLE_HEADER
    assert [P.get_value(dec.buf, data, j, enc_kind) for j in range(channels * n)] == vals


def test_check_samples_names_the_bad_field():
    b = bytearray(P.SAMPLE_HEADER + 10)
    P.put_samples_header(b, 0, 0, 3, 4, P.ENC_12)
    with pytest.raises(P.ProtocolError, match="need 25 bytes, frame has 17"):
        P.check_samples(b, 0, len(b))
    b[6] = 11
    with pytest.raises(P.ProtocolError, match="encoding 11"):
        P.check_samples(b, 0, len(b))


def test_sample_gap_wraps():
    assert P.sample_gap(5, 5) == 0
    assert P.sample_gap(69, 5) == 64
    assert P.sample_gap(3, P.INDEX_MASK - 2) == 6      # across the 2**30 wrap
    assert P.sample_gap(0, 64) == -64


def test_bandwidth_budget_matches_encoded_frames():
    # the budget in the module docstring, computed from real frame lengths
    for enc_kind, n in ((P.ENC_12, 32), (P.ENC_16, 8), (P.ENC_12, 64)):
        enc = P.Encoder()
        length = P.put_samples_header(enc.buf, P.HEADER, 0, 3, n, enc_kind)
        frame = enc.finish(P.T_SAMPLES, length)
        assert P.stream_bytes_per_s(3, 2000, n, enc_kind) == -(-2000 * frame // n)
    assert P.stream_bytes_per_s(3, 2000, 32, P.ENC_12) == 10188     # 88 % of 115200 8N1
    assert P.stream_bytes_per_s(3, 2000, 32, P.ENC_12) < 115200 // 10
    assert P.stream_bytes_per_s(3, 2000, 8, P.ENC_12) > 115200 // 10


def test_state_actuator_info_payloads_round_trip():
    b = bytearray(200)
    n = P.put_state(b, 3, 77, -1, 4, 16000, 1, [-90, 0, 45], [0, 65535, 123], [4095, 0, 7], 0x21)
    d = P.parse_state(b, 3, n)
    assert (d["windows"], d["decision"], d["raw_class"], d["confidence"], d["hold"]) == (77, -1, 4, 16000, 1)
    assert (d["angles"], d["duty"], d["forces"], d["faults"]) == ([-90, 0, 45], [0, 65535, 123], [4095, 0, 7], 0x21)
    with pytest.raises(P.ProtocolError, match="STATE payload is 40 bytes"):
        P.parse_state(b, 3, 40)
    n = P.put_actuators(b, 0, 1000, [1500, 2000, 1000], 0b101, [0, 30000, 1], 0b010)
    assert P.parse_actuators(b, 0, n) == (1000, {0: 1500, 2: 1000}, {1: 30000})
    n = P.put_state(b, 0, 1, 0, 0, 99999, 0, [40000], [-5], [70000], 0)   # clamped to the fields
    d = P.parse_state(b, 0, n)
    assert (d["confidence"], d["angles"], d["duty"], d["forces"]) == (65535, [32767], [0], [65535])
    info = P.info_payload(3, 2000, 0, 4095, 3, 3, P.MODE_STREAM, P.IF_SIMULATED, 128, 64,
                          "myohand test", ("rest", "open"))
    d = P.parse_info(info, 0, len(info))
    assert (d["version"], d["fs"], d["adc_max"], d["mode"], d["window"], d["hop"]) == (P.VERSION, 2000, 4095, 2, 128, 64)
    assert d["firmware"] == "myohand test" and d["class_names"] == ("rest", "open")
    with pytest.raises(P.ProtocolError, match="INFO payload"):
        P.parse_info(info, 0, len(info) - 1)


# --- the same module under the real MicroPython interpreter ---

_MPY_SCRIPT = r"""
import micropython
from array import array
from host import protocol as P
enc = P.Encoder()
dec = P.Decoder()
garbage = bytearray(b'\xa5\x5a\x01\x02\x30\x00\x10\x00zzzz\xa5')
res = array('i', [0, 0])
def one(k):
    off = P.HEADER
    length = P.put_samples_header(enc.buf, off, k * 32, 3, 32, P.ENC_12)
    for j in range(96):
        P.put_value(enc.buf, off + P.SAMPLE_HEADER, j, (j * 37 + k * 101) & 4095, P.ENC_12)
    n = enc.finish(P.T_SAMPLES, length)
    i = dec.feed(garbage)
    i = 0
    got = 0
    while True:
        t = dec.poll()
        if t == P.NONE:
            if i >= n:
                break
            i = dec.feed(enc.buf, i, n)
            continue
        if t == P.T_SAMPLES:
            s = 0
            d = dec.pos + P.SAMPLE_HEADER
            for j in range(96):
                s += P.get_value(dec.buf, d, j, P.ENC_12)
            got += s
    while dec.flush():
        while dec.poll() != P.NONE:
            pass
    res[0] = n
    res[1] = got
def locked():
    micropython.heap_lock()
    try:
        for k in range(1, 6):
            one(k)
    finally:
        micropython.heap_unlock()
one(0)
locked()
print('ok', res[0], res[1], dec.frames, dec.lost, dec.crc_errors > 0, dec.skipped)
"""


@pytest.mark.mcu
def test_encode_decode_allocation_free_under_micropython():
    out = run_micropython(_MPY_SCRIPT).split()
    assert out[0] == "ok"
    n, total, frames, lost = map(int, out[1:5])
    assert n == P.OVERHEAD + P.SAMPLE_HEADER + 144
    assert total == sum((j * 37 + 5 * 101) & 4095 for j in range(96))
    assert (frames, lost) == (6, 0)
    assert out[5] == "True"


_BYTES_SCRIPT = r"""
from host import protocol as P
enc = P.Encoder()
enc.seq = 65533
res = []
for k in range(4):
    length = P.put_samples_header(enc.buf, P.HEADER, (1 << 30) - 2 + k, 3, 5, P.ENC_12 if k % 2 else P.ENC_16)
    for j in range(15):
        P.put_value(enc.buf, P.HEADER + P.SAMPLE_HEADER, j, (j * 911 + k * 4000) & 4095, P.ENC_12 if k % 2 else P.ENC_16)
    res.append(bytes(enc.buf[:enc.finish(P.T_SAMPLES, length)]))
n = P.put_state(enc.buf, P.HEADER, 5, -1, 3, 12000, 1, [-30, 10, 90], [0, 40000, 65535], [1, 2, 4095], 3)
res.append(bytes(enc.buf[:enc.finish(P.T_STATE, n)]))
n = P.put_actuators(enc.buf, P.HEADER, 12345, [500, 1500, 2500], 7, [1, 2, 3], 5)
res.append(bytes(enc.buf[:enc.finish(P.T_ACTUATORS, n)]))
res.append(bytes(enc.buf[:enc.frame(P.C_SIM_GESTURE, b'open')]))
print(''.join('%02x' % v for r in res for v in r))
"""


@pytest.mark.mcu
def test_cpython_and_micropython_encode_identical_bytes():
    ns = {}
    import contextlib
    import io
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        exec(compile(_BYTES_SCRIPT, "bytes_script", "exec"), ns)
    cpy = buf.getvalue().strip()
    mpy = run_micropython(_BYTES_SCRIPT).strip()
    assert len(cpy) > 200 and mpy == cpy
    # and the desktop decoder accepts what MicroPython built
    dec, got = decode_all(bytes.fromhex(mpy))
    assert [t for _, t, _, _ in got] == [P.T_SAMPLES] * 4 + [P.T_STATE, P.T_ACTUATORS, P.C_SIM_GESTURE]
    assert dec.lost == 0 and [s for s, *_ in got] == [65533, 65534, 65535, 0, 1, 2, 3]


@pytest.mark.mcu
def test_micropython_decoder_resyncs_like_cpython():
    rnd = random.Random(7)
    sent = encode([(rnd.choice(FRAME_TYPES), os.urandom(rnd.randint(0, 30))) for _ in range(30)])
    stream = bytearray()
    for i, (_, _, _, w) in enumerate(sent):
        if i % 4 == 1:
            stream += w[: len(w) // 2]           # half a frame
        elif i % 4 == 2:
            stream += bytes([rnd.randint(0, 255) for _ in range(7)]) + w
        else:
            stream += w
    code = r"""
from host import protocol as P
data = bytes.fromhex('%s')
dec = P.Decoder()
i = 0
seqs = []
while True:
    t = dec.poll()
    if t != P.NONE:
        seqs.append(dec.seq)
        continue
    if i < len(data):
        i = dec.feed(data, i, min(len(data), i + 13))
    elif not dec.flush():
        break
print(' '.join(str(s) for s in seqs), '|', dec.lost, dec.dups)
""" % stream.hex()
    mpy = run_micropython(code).strip()
    dec, got = decode_all(bytes(stream), [13])
    assert mpy == "%s | %d %d" % (" ".join(str(s) for s, *_ in got), dec.lost, dec.dups)
    # 8 half frames (i % 4 == 1); the last one (i = 29) has no successor to reveal the gap
    assert dec.lost == 7
