"""The posture record and its slot store (format in `device.safety.posture`'s
module doc): `record_len`, `encode`, `decode` and `FileStore`, one file per
slot. `device.safety.posture` re-exports these names."""

from device.crc import crc32_into

RECORD_VERSION = 2
SLOTS = 2               # slots per place (the newest valid one is never overwritten)
_MAGIC0 = 0x4D          # "M"
_MAGIC1 = 0x48          # "H"
_MOVING = 0x80          # count-byte flag of a mid-movement record
_COUNT_MAX = (1 << 30) - 1   # write / error counters stop here (small ints on 32-bit ports)


def record_len(n):
    return 4 + 2 * n + 1 + 4


def encode(buf, pos, n, gen, moving=False):
    """Write the record of `pos[:n]` (deci-degrees) with generation `gen`
    (u8) into `buf` (record_len(n) bytes); `moving`: a mid-movement record
    (the posture may be ahead of it; bit 7 of the count byte).
    Allocation-free."""
    buf[0] = _MAGIC0
    buf[1] = _MAGIC1
    buf[2] = RECORD_VERSION
    buf[3] = n | _MOVING if moving else n
    p = 4
    for i in range(n):
        v = pos[i] & 0xFFFF
        buf[p] = v & 0xFF
        buf[p + 1] = v >> 8
        p += 2
    buf[p] = gen & 0xFF
    crc32_into(buf, 0, p + 1, buf, p + 1)


def decode(b, n, out, lo=None, hi=None):
    """Angles of a valid record `b` into `out[:n]`; returns its generation,
    or -1 if `b` is missing, short, of another version or servo count,
    fails its CRC, or (with `lo`/`hi`, per servo) has an angle outside
    lo[i]..hi[i] (`out` is then left unchanged). Boot-only:
    `device.safety.posture_boot`."""
    from device.safety.posture_boot import decode as d
    return d(b, n, out, lo, hi)


class FileStore:
    """One small file per slot (`path + ".0"`, `path + ".1"`) on any file
    system. A slot is rewritten in place (opened "r+b" when it already has
    the record's size, so on FAT no cluster is freed or allocated and the
    other slot's file is not touched; on LittleFS the file is committed at
    close); a new slot file is created with "wb". No rename is needed: a
    cut mid-write tears only the slot being written. What no slot layout
    can cover is the file system's own metadata (FAT rewrites the directory
    sector in place; LittleFS is copy-on-write)."""

    slots = SLOTS

    def __init__(self, path="posture"):
        self.path = path
        self.writes = 0

    def load(self, i):
        try:
            with open(self.path + "." + str(i), "rb") as f:
                return f.read()
        except OSError:
            return None

    def save(self, i, buf):
        import os
        p = self.path + "." + str(i)
        mode = "wb"
        try:
            if os.stat(p)[6] == len(buf):
                mode = "r+b"
        except OSError:
            pass
        with open(p, mode) as f:
            f.write(buf)
        if self.writes < _COUNT_MAX:
            self.writes += 1
