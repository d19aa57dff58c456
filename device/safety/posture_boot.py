"""Boot-only part of `device.safety.posture`: reading and judging the saved records
(`PostureKeeper.restore`, `trusted`, `load` and `decode` call these). A
board compiles it once at boot and forgets it (`device.board_main`), so its
code costs no RAM while the hand runs. Allocation-free."""

from device.crc import crc32_into
from device.safety.posture import R_EMPTY, R_FAST, R_INVALID, R_STORE
from device.safety.posture_store import RECORD_VERSION, SLOTS, _MAGIC0, _MAGIC1, _MOVING, record_len

_crc = bytearray(4)     # decode's CRC scratch


def decode(b, n, out, lo=None, hi=None):
    """Angles of a valid record `b` into `out[:n]`; returns its generation,
    or -1 if `b` is missing, short, of another version or servo count,
    fails its CRC, or (with `lo`/`hi`, per servo) has an angle outside
    lo[i]..hi[i] (`out` is then left unchanged)."""
    if b is None or len(b) < record_len(n):
        return -1
    if b[0] != _MAGIC0 or b[1] != _MAGIC1 or b[2] != RECORD_VERSION or b[3] & 0x7F != n:
        return -1
    p = 4 + 2 * n
    c = _crc
    crc32_into(b, 0, p + 1, c, 0)
    if c[0] != b[p + 1] or c[1] != b[p + 2] or c[2] != b[p + 3] or c[3] != b[p + 4]:
        return -1
    if lo is not None:
        for i in range(n):
            v = b[4 + 2 * i] | (b[5 + 2 * i] << 8)
            v = v - 0x10000 if v & 0x8000 else v
            if v < lo[i] or v > hi[i]:
                return -1
    for i in range(n):
        v = b[4 + 2 * i] | (b[5 + 2 * i] << 8)
        out[i] = v - 0x10000 if v & 0x8000 else v
    return b[p]


def restore(self):
    """The saved posture (array('i'), deci-degrees, every angle inside
    its servo's travel) or None; `status` says which: R_FAST, R_STORE,
    R_EMPTY (nothing was ever written) or R_INVALID (records, none
    valid). Also finds each place's slot to write next."""
    out = self.restored
    a = load(self, 0, out)
    b = load(self, 1, self.saved)
    self.has_saved = b == R_STORE
    self.saved_moving = self.moving[1] != 0
    self.stale = False
    if a == R_STORE:
        self.status = R_FAST
        self.source = "fast"
    elif b == R_STORE:
        self.status = R_STORE
        self.source = "store"
        for i in range(self.n):
            out[i] = self.saved[i]
        # the servos may be ahead of this record (device.safety.posture's docstring, "Stale")
        self.stale = self.saved_moving or (self.valid[1] < SLOTS and (self.gen[1] != 0 or self.bad[1] != 0))
    else:
        self.status = R_INVALID if a == R_INVALID or b == R_INVALID else R_EMPTY
        self.source = None
        return None
    for i in range(self.n):
        self.last[i] = out[i]
    return out


def trusted(self):
    """After restore(): True if its posture may be commanded at power-up.
    False if it is stale (`stale`), or, for a record of the store, if
    the store does not take a write now (the record is rewritten to the
    other slot: a full flash fails, so its record may be behind the
    servos); the failed write is the visible store fault (`failing`)."""
    if self.status == R_FAST:
        return True
    if self.status != R_STORE or self.stale:
        return False
    if not self._save(self.restored):
        self.stale = True
    return not self.stale


def load(self, j, out):
    """Newest valid record of place `j` (0 fast, 1 store) into `out`:
    R_STORE if there is one, else R_INVALID (a slot holds something that
    fails its checks, or reading raised) or R_EMPTY (every slot None,
    empty, all 0x00 or all 0xFF: erased). Sets gen[j], slot[j], next[j]."""
    st = self.fast if j == 0 else self.store
    self.gen[j] = -1
    self.slot[j] = -1
    self.next[j] = 0
    self.moving[j] = 0
    self.valid[j] = 0
    self.bad[j] = 0
    if st is None:
        return R_EMPTY
    n = self.n
    tmp = self.tmp
    r = R_EMPTY
    for i in range(SLOTS):
        try:
            b = st.load(i)
        except Exception:
            r = R_INVALID
            self.bad[j] = 1
            continue
        g = decode(b, n, tmp, self.lo, self.hi)
        if g < 0:
            if b is not None and len(b):
                v = b[0]
                for x in b:
                    if x != v or (v != 0 and v != 0xFF):
                        r = R_INVALID
                        self.bad[j] = 1
                        break
            continue
        self.valid[j] += 1
        d = (g - self.gen[j]) & 0xFF
        if self.gen[j] < 0 or 0 < d < 0x80:      # newer (serial numbers mod 256)
            self.gen[j] = g
            self.slot[j] = i
            self.next[j] = (i + 1) % SLOTS
            self.moving[j] = b[3] & _MOVING
            for k in range(n):
                out[k] = tmp[k]
    return R_STORE if self.gen[j] >= 0 else r
