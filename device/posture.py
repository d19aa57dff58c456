"""The hand's last posture, kept across resets, watchdog resets and power-off.

At boot the application commands the saved posture (`PostureKeeper.restore`),
so a reset in the middle of a grasp keeps the grip: the servos are told to
stay where they were last told to be. Two places, both optional:

- `fast`: memory that survives a reset but not power-off (RP2040 watchdog
  scratch registers, ESP32 RTC memory, `SimRtc` in hal_sim). Written every
  window the commanded posture changes; no wear, allocation-free.
- `store`: a non-volatile record (`FileStore`: a 14-byte file, so a power
  cut leaves the old or the new record, never half of one: on LittleFS
  (rp2, ESP32) rewritten in place, since LittleFS commits a file atomically
  when it is closed; elsewhere written to a temporary name and renamed over
  the old one; `MemStore` in hal_sim). Written:
  - when the posture has settled (unchanged for POSTURE_SETTLE_WINDOWS) more
    than one window's slew step (`lag_dd`: SERVO_SLEW_DDPS x hop, as
    `device.servo`) from the record on any servo: at once. A power cut after
    a settled movement then restores a posture within one slew step of
    where the servos were, never a jump;
  - when it has settled with a smaller change (a servo moved at least
    POSTURE_SAVE_MIN_DD): at most once per POSTURE_SAVE_MIN_S;
  - during a movement, each time a servo gets more than
    POSTURE_MOVING_SAVE_DD from the record (0: off): a power cut
    mid-movement, or within the settle time after it, restores a posture
    at most that far from where the servos were commanded. That is still a
    jump (the servos have no position feedback): only a write per window of
    movement would bound it by one slew step, at a flash write every 32 ms
    of movement (a loop stall: a Pico runs no code from its flash while
    programming it).
  At most one write per settle event (after it the record equals the
  posture) and one per POSTURE_MOVING_SAVE_DD of movement, so flash wear
  follows the user's movements, not time. A failing store is counted
  (`errors`, `last_error`), retried at most once per POSTURE_SAVE_MIN_S,
  and never stops the hand.

Record (both places): b"MH", version 1, servo count n, n x int16 angles
(deci-degrees, little-endian), generation u16, checksum u16 (Fletcher-16
over the bytes before it). A record that fails any check is ignored.
"""

from array import array

from device.servo import slew_step_dd

RECORD_VERSION = 1
_MAGIC0 = 0x4D          # "M"
_MAGIC1 = 0x48          # "H"
_COUNT_MAX = (1 << 30) - 1   # write / error counters stop here (small ints on 32-bit ports)


def record_len(n):
    return 4 + 2 * n + 4


def _fletcher(b, n):
    s1 = 0
    s2 = 0
    for i in range(n):
        s1 = (s1 + b[i]) % 255
        s2 = (s2 + s1) % 255
    return (s2 << 8) | s1


def encode(buf, pos, n, gen):
    """Write the record of `pos[:n]` (deci-degrees) with generation `gen`
    into `buf` (record_len(n) bytes); allocation-free."""
    buf[0] = _MAGIC0
    buf[1] = _MAGIC1
    buf[2] = RECORD_VERSION
    buf[3] = n
    p = 4
    for i in range(n):
        v = pos[i] & 0xFFFF
        buf[p] = v & 0xFF
        buf[p + 1] = v >> 8
        p += 2
    buf[p] = gen & 0xFF
    buf[p + 1] = (gen >> 8) & 0xFF
    c = _fletcher(buf, p + 2)
    buf[p + 2] = c & 0xFF
    buf[p + 3] = c >> 8


def decode(b, n, out):
    """Angles of a valid record `b` into `out[:n]`; returns its generation,
    or -1 if `b` is missing, short, of another version or corrupt."""
    if b is None or len(b) < record_len(n):
        return -1
    if b[0] != _MAGIC0 or b[1] != _MAGIC1 or b[2] != RECORD_VERSION or b[3] != n:
        return -1
    p = 4 + 2 * n
    if _fletcher(b, p + 2) != b[p + 2] | (b[p + 3] << 8):
        return -1
    for i in range(n):
        v = b[4 + 2 * i] | (b[5 + 2 * i] << 8)
        out[i] = v - 0x10000 if v & 0x8000 else v
    return b[p] | (b[p + 1] << 8)


def on_littlefs(path):
    """True if `path` lies on MicroPython's LittleFS (`vfs.VfsLfs1/2`, whose
    files are committed atomically at close); False if not or unknown (no
    `vfs.mount()` listing before MicroPython 1.24, CPython)."""
    try:
        import os
        import vfs
        if not path.startswith("/"):
            path = os.getcwd().rstrip("/") + "/" + path
        best = None
        n = -1
        for fs, mnt in vfs.mount():
            m = mnt.rstrip("/")
            if (path == m or path.startswith(m + "/")) and len(m) > n:
                best = fs
                n = len(m)
        return best is not None and "VfsLfs" in str(type(best))
    except Exception:
        return False


class FileStore:
    """A record in a small file. `in_place` (default: `on_littlefs(path)`):
    rewritten in place (LittleFS: atomic at close; about a quarter of the
    flash erases of the other way, `benchmarks/posture_wear.py`); else
    written to `path + ".tmp"` and renamed over `path`."""

    def __init__(self, path="posture.bin", in_place=None):
        self.path = path
        self.tmp = path + ".tmp"
        self.in_place = on_littlefs(path) if in_place is None else bool(in_place)
        self.writes = 0

    def load(self):
        """The record, or None. If the file is missing (a power cut between
        the remove and the rename of a file system whose rename does not
        replace), the complete temporary file stands in for it."""
        for p in (self.path, self.tmp):
            try:
                with open(p, "rb") as f:
                    return f.read()
            except OSError:
                pass
        return None

    def save(self, buf):
        if self.in_place:
            with open(self.path, "wb") as f:
                f.write(buf)
            if self.writes < _COUNT_MAX:
                self.writes += 1
            return
        import os
        with open(self.tmp, "wb") as f:
            f.write(buf)
        try:
            os.rename(self.tmp, self.path)
        except OSError:             # a file system whose rename does not replace (FAT)
            try:
                os.remove(self.path)
            except OSError:
                pass
            os.rename(self.tmp, self.path)
        if self.writes < _COUNT_MAX:
            self.writes += 1


class MemStore:
    """Simulated non-volatile store (hal_sim): survives resets and power-off
    of the simulated board; counts writes (flash wear)."""

    def __init__(self):
        self.data = None
        self.writes = 0
        self.fail = False           # fault knob: writes raise OSError

    def load(self):
        return None if self.data is None else bytes(self.data)

    def save(self, buf):
        if self.fail:
            raise OSError(5)
        self.data = bytes(buf)
        if self.writes < _COUNT_MAX:
            self.writes += 1


class SimRtc:
    """Simulated reset-surviving RAM (hal_sim): kept over a reset, lost at
    power-off (`power_off()`)."""

    def __init__(self):
        self.data = None
        self.writes = 0

    def read(self):
        return None if self.data is None else bytes(self.data)

    def write(self, buf):
        if self.data is None or len(self.data) != len(buf):
            self.data = bytearray(len(buf))
        d = self.data
        for i in range(len(buf)):
            d[i] = buf[i]
        if self.writes < _COUNT_MAX:
            self.writes += 1

    def power_off(self):
        self.data = None


class PostureKeeper:
    """Saves the commanded posture (see the module docstring) and gives it
    back at boot. `writes` counts non-volatile writes, `errors` failed ones;
    `lag_dd` (array('i'), per servo) is the largest difference from the
    record a settled posture may keep (one window's slew step)."""

    def __init__(self, n, cfg, hop_us, store=None, fast=None):
        self.n = n
        self.store = store
        self.fast = fast
        self.buf = bytearray(record_len(n))
        self.last = array("i", bytes(4 * n))
        self.saved = array("i", bytes(4 * n))
        self.restored = array("i", bytes(4 * n))
        self.lag_dd = array("i", [slew_step_dd(s, hop_us) for s in cfg.SERVO_SLEW_DDPS[:n]])
        self.has_saved = False
        self.gen = 0
        self.still = 0
        self.settle = cfg.POSTURE_SETTLE_WINDOWS
        self.min_dd = cfg.POSTURE_SAVE_MIN_DD
        self.moving_dd = cfg.POSTURE_MOVING_SAVE_DD
        # windows between two rate-limited writes, and between retries of a failing store
        self.min_windows = cfg.POSTURE_SAVE_MIN_S * (1000000 // hop_us)
        self.since = self.min_windows
        self.pending = False        # moved since the last decision on a settled posture
        self.failing = False        # the last write failed
        self.writes = 0
        self.errors = 0
        self.last_error = None
        self.source = None          # where `restore` found the posture: "fast", "store" or None

    def restore(self):
        """The saved posture (array('i'), deci-degrees) or None (first boot)."""
        out = self.restored
        best = -1
        if self.fast is not None:
            try:
                best = decode(self.fast.read(), self.n, out)
            except Exception:
                best = -1
            if best >= 0:
                self.source = "fast"
        if best < 0 and self.store is not None:
            try:
                best = decode(self.store.load(), self.n, out)
            except Exception as e:
                self.last_error = e
                best = -1
            if best >= 0:
                self.source = "store"
        if best < 0:
            return None
        self.gen = best
        for i in range(self.n):
            self.saved[i] = out[i]
            self.last[i] = out[i]
        self.has_saved = self.source == "store"
        return out

    def begin(self, pos):
        """The posture commanded at boot (restored or first boot): remembered
        as the current one; written at once if nothing was saved yet."""
        for i in range(self.n):
            self.last[i] = pos[i]
        self.still = 0
        self.pending = True
        self._fast(pos)
        if not self.has_saved:
            self.pending = not self._save(pos)

    def update(self, pos):
        """Once per window with the commanded posture (deci-degrees)."""
        n = self.n
        last = self.last
        moved = False
        for i in range(n):
            if pos[i] != last[i]:
                moved = True
                last[i] = pos[i]
        if self.since < self.min_windows:
            self.since += 1
        if moved:
            self.still = 0
            self.pending = True
            self._fast(pos)
            if self.moving_dd > 0 and self.store is not None \
                    and (not self.failing or self.since >= self.min_windows) and self._far(pos, self.moving_dd):
                self._save(pos)                 # mid-movement record; the settled one still follows
            return
        if self.still < self.settle:
            self.still += 1
        if self.pending and self.still >= self.settle:
            due = self._due(pos)
            if due == 0:
                self.pending = False            # nothing to write until the next movement
            elif self.since >= self.min_windows or (due == 2 and not self.failing):
                self.pending = not self._save(pos)

    def _far(self, pos, dd):
        """A servo is more than `dd` from the record (or there is none)."""
        if not self.has_saved:
            return True
        for i in range(self.n):
            d = pos[i] - self.saved[i]
            if d > dd or -d > dd:
                return True
        return False

    def _due(self, pos):
        """2: a servo is more than its slew step from the record (write now);
        1: one moved at least POSTURE_SAVE_MIN_DD (rate-limited); 0: neither."""
        if not self.has_saved:
            return 2
        due = 0
        for i in range(self.n):
            d = pos[i] - self.saved[i]
            if d < 0:
                d = -d
            if d > self.lag_dd[i]:
                return 2
            if d >= self.min_dd:
                due = 1
        return due

    def _fast(self, pos):
        if self.fast is None:
            return
        encode(self.buf, pos, self.n, self.gen)
        try:
            self.fast.write(self.buf)
        except Exception as e:
            if self.errors < _COUNT_MAX:
                self.errors += 1
            self.last_error = e

    def _save(self, pos):
        """Write the record of `pos`; False if the store failed."""
        self.since = 0
        if self.store is None:
            return True
        self.gen = (self.gen + 1) & 0xFFFF
        encode(self.buf, pos, self.n, self.gen)
        try:
            self.store.save(self.buf)
        except Exception as e:
            if self.errors < _COUNT_MAX:
                self.errors += 1
            self.last_error = e
            self.failing = True
            return False
        for i in range(self.n):
            self.saved[i] = pos[i]
        self.has_saved = True
        self.failing = False
        if self.writes < _COUNT_MAX:
            self.writes += 1
        return True
