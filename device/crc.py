"""CRC-32 (IEEE 802.3, the same as zlib.crc32) as two 16-bit halves, so every
intermediate stays below 2**16 (no long ints on a 32-bit board); allocation-free.
Used by the link's frames (`device.link.frames`) and the posture store's
records (`device.safety.posture`)."""

from array import array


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
