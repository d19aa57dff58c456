"""Link budget and codec speed of host/protocol.py (prints numbers; no asserts).

    .venv/bin/python benchmarks/link_bandwidth.py

1. bytes/s of full-rate streaming (3 ch x 2000 Hz) per samples-per-frame and
   encoding, and the share of UART 115200 / 921600 (8N1) and USB CDC;
2. time to build one 32-sample T_SAMPLES frame (pack + CRC) and to decode it,
   under CPython and under the real micropython (unix port, pure-Python CRC).
"""

import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from host import protocol as P  # noqa: E402

LINKS = (("UART 115200", 11520), ("UART 921600", 92160), ("USB CDC FS", 1000000))

_CODEC = r"""
import time
from host import protocol as P
enc = P.Encoder()
dec = P.Decoder()
def frame(k):
    length = P.put_samples_header(enc.buf, P.HEADER, k * 32, 3, 32, P.ENC_12)
    for j in range(96):
        P.put_value(enc.buf, P.HEADER + P.SAMPLE_HEADER, j, (j * 37 + k) & 4095, P.ENC_12)
    return enc.finish(P.T_SAMPLES, length)
def crc_py(n):
    P.crc32_into_py(enc.buf, 2, n - 4, enc.buf, n - 4)
def decode(n):
    dec.feed(enc.buf, 0, n)
    t = dec.poll()
    s = 0
    for j in range(96):
        s += P.get_value(dec.buf, dec.pos + P.SAMPLE_HEADER, j, P.ENC_12)
    return s
try:
    now = time.ticks_us
    diff = time.ticks_diff
except AttributeError:
    now = lambda: int(time.perf_counter() * 1000000)
    diff = lambda a, b: a - b
K = 300
t0 = now()
for k in range(K):
    n = frame(k)
t1 = now()
for k in range(K):
    crc_py(n)
t2 = now()
for k in range(K):
    decode(n)
t3 = now()
print(diff(t1, t0) / K, diff(t2, t1) / K, diff(t3, t2) / K, n)
"""


def main():
    print("full-rate streaming, 3 channels x 2000 Hz (bytes/s; share of the link)")
    print("%-9s %-6s %8s  %s" % ("N/frame", "enc", "B/s", "  ".join("%-12s" % l for l, _ in LINKS)))
    for enc in (P.ENC_12, P.ENC_16):
        for n in (8, 16, 32, 64):
            bps = P.stream_bytes_per_s(3, 2000, n, enc)
            print("%-9d %-6d %8d  %s" % (n, enc, bps, "  ".join("%10.1f %%" % (100.0 * bps / c)
                                                                  for _, c in LINKS)))
    print("fallback at 115200: decim 2 (1000 Hz), N=32: %d B/s (%.0f %%)"
          % (P.stream_bytes_per_s(3, 2000, 32, P.ENC_12, 2), 100.0 * P.stream_bytes_per_s(3, 2000, 32, P.ENC_12, 2) / 11520))
    state = P.OVERHEAD + P.put_state(bytearray(64), 0, 0, 0, 0, 0, 0, [0] * 3, [0] * 3, [0] * 3, 0, 0)
    print("T_STATE per window: %d bytes x %.2f/s = %.0f B/s" % (state, 2000 / 64, state * 2000 / 64))

    print("\ncodec, one 32-sample frame (us): build (pack + CRC) / pure-Python CRC only / decode")
    for name, cmd in (("cpython", [sys.executable, "-c", _CODEC]),
                      ("micropython", [os.path.join(os.path.dirname(sys.executable), "micropython"), "-c", _CODEC])):
        env = dict(os.environ, MICROPYPATH=os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                   PYTHONPATH=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        try:
            out = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120).stdout.split()
            build, crc, dec, n = map(float, out)
            print("%-12s build %7.1f  crc %7.1f  decode %7.1f  (frame %d bytes; %.1f %% of one core at 62.5 frames/s)"
                  % (name, build, crc, dec, n, 100 * 62.5 * (build + dec) / 1e6))
        except (OSError, ValueError, subprocess.TimeoutExpired) as e:
            print("%-12s unavailable: %s" % (name, e))


if __name__ == "__main__":
    main()
