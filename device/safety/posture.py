"""The hand's last posture, kept across resets, watchdog resets and power-off.

At boot `PostureKeeper.restore()` gives back the last commanded posture,
validated, or None with the reason in `status` (R_EMPTY: nothing was ever
written, a first boot; R_INVALID: records exist but none passes its checks).
What the servos do with None is the caller's decision (`device.app`).

Two places, both optional, each a *slot store* with `slots` (>= 2) slots:
`load(i)` -> the bytes of slot i or None, `save(i, buf)`:

- `fast`: memory that survives a reset but not power-off (RP2040 watchdog
  scratch registers, ESP32 RTC memory, `hal_sim.flash.SimRtc`). Written
  every window the commanded posture changes; no wear, allocation-free.
- `store`: non-volatile (`FileStore`: one small file per slot, on any file
  system, FAT included; CircuitPython `NvmStore`; `hal_sim.flash.MemStore`).

Every write goes to the slot that does not hold the newest valid record,
with the next generation; reading takes the newest valid slot. So a power
cut or reset at any byte of a write, on any backend, leaves the previous
record readable (tests/test_posture_slots.py cuts every byte of every
write: `hal_sim.flash.CutStore`). Every identifier here is compiled on the
board at boot (a qstr each): the simulated stores and the tools' reader
(`hal_sim.flash.read_newest`) live in hal_sim. A failed write (OSError: a full flash) is
retried on the same slot (the newest valid one is never overwritten) and
is a visible fault: `failing` (STATE flag ST_STORE_FAULT, the LED's
store-fault blink, `device.app`), `errors` (the App's counter:
`app.posture.errors`), `last_error`; it never moves the hand. Writes of `store`:
  - when the posture has settled (unchanged for POSTURE_SETTLE_WINDOWS) more
    than one window's slew step (`lag_dd`: SERVO_SLEW_DDPS x hop, as
    `device.hand.servo`) from the record on any servo: at once;
  - when it has settled with a smaller change (a servo moved at least
    POSTURE_SAVE_MIN_DD): at most once per POSTURE_SAVE_MIN_S;
  - before the first pulse off a settled record (`ahead`), then each time
    a servo gets more than POSTURE_MOVING_SAVE_DD from the record (0: off).
  At most one write per settle event and one per POSTURE_MOVING_SAVE_DD of
  movement; a failing store is retried at most once per POSTURE_SAVE_MIN_S.

What a power cut restores (the servos have no position feedback, so this is
how far the power-up command can be from where they were commanded):
  - cut while settled, no write under way: that posture (`ahead`);
  - cut during a movement, or during any write (the write is lost, the
    previous record is read): within POSTURE_MOVING_SAVE_DD + one slew step
    on every servo (the record was at most POSTURE_MOVING_SAVE_DD away the
    window before the write, and the posture moves at most one slew step per
    window). The write that follows a grasp is such a write: a cut during it
    restores the last mid-movement record, at most that far back.
  A reset (RAM kept) restores the posture of the last window exactly, or,
  torn mid-write, that of the window before (one slew step).

Stale: a record of the store that may be more than one slew step behind
the servos is not commanded at power-up (`stale`, `trusted()`; `device.app`
then leaves the servos limp, as without a record): a mid-movement record
(written before the first pulse off a settled record, then every
POSTURE_MOVING_SAVE_DD; flag bit 7 of the count byte),
a newest record whose other slot fails its checks or is missing (a torn
write; generation 0 alone is the first record, and 255 is followed by 1),
or a store that does not take a write at power-up (`trusted()` rewrites the
record to the other slot: a full flash fails, and its record can be behind).

Record: b"MH", RECORD_VERSION, servo count n (bit 7: mid-movement), n x int16 angles
(deci-degrees, little-endian), generation u8 (serial number: a is newer
than b if (a - b) mod 256 is 1..127), CRC-32 (device.crc) of the bytes
before it. A record is rejected if it is short, of another version or servo
count, fails its CRC, or has an angle outside its servo's travel
(SERVO_MIN_DD..SERVO_MAX_DD): never clamped into it. A slot that reads as
None, empty, all 0x00 or all 0xFF counts as empty (erased), not invalid.
"""

from array import array

from device.hand.servo import slew_step_dd
from device.safety.posture_store import (RECORD_VERSION, SLOTS, _COUNT_MAX, FileStore,  # noqa: F401
                                         decode, encode, record_len)

# restore() outcome (`PostureKeeper.status`; 0 before restore() runs)
R_FAST = 1              # restored from the reset-surviving RAM
R_STORE = 2             # restored from the non-volatile store
R_EMPTY = 3             # no record anywhere: a first boot (restore() -> None)
R_INVALID = 4           # records exist, none valid (torn, corrupt, out of range, other format)



class PostureKeeper:
    """Saves the commanded posture (see the module docstring) and gives it
    back at boot. `writes` counts non-volatile writes, `errors` failed ones
    (either place), `failing` is True while the last write of the store
    failed; `lag_dd` (array('i'), per servo) is the largest difference from
    the record a settled posture may keep (one window's slew step);
    `status` (R_*) and `source` ("fast", "store" or None) say what
    `restore()` found. Per place (index 0 `fast`, 1 `store`): `gen` the
    generation of its newest valid record (-1 none), `slot` its slot, `next`
    the slot written next (the other one)."""

    def __init__(self, n, cfg, hop_us, store=None, fast=None):
        self.n = n
        self.store = store
        self.fast = fast
        self.buf = bytearray(record_len(n))
        self.last = array("i", bytes(4 * n))
        self.saved = array("i", bytes(4 * n))
        self.restored = array("i", bytes(4 * n))
        self.tmp = array("i", bytes(4 * n))
        self.lo = array("i", cfg.SERVO_MIN_DD[:n])
        self.hi = array("i", cfg.SERVO_MAX_DD[:n])
        self.lag_dd = array("i", [slew_step_dd(s, hop_us) for s in cfg.SERVO_SLEW_DDPS[:n]])
        self.gen = array("i", [-1, -1])
        self.slot = array("i", [-1, -1])
        self.next = array("i", [0, 0])
        self.moving = array("i", [0, 0])    # per place: its newest valid record is a mid-movement one
        self.valid = array("i", [0, 0])     # per place: valid slots found by load()
        self.bad = array("i", [0, 0])       # per place: load() found a slot failing its checks
        self.stale = False          # restore(): the store's record may be behind the servos
        self.saved_moving = False   # the store's newest record is a mid-movement one
        self.has_saved = False
        self.still = 0
        self.settle = cfg.POSTURE_SETTLE_WINDOWS
        self.min_dd = cfg.POSTURE_SAVE_MIN_DD
        self.moving_dd = cfg.POSTURE_MOVING_SAVE_DD
        # windows between two rate-limited writes, and between retries of a failing store
        self.min_windows = cfg.POSTURE_SAVE_MIN_S * (1000000 // hop_us)
        self.since = self.min_windows
        self.pending = False        # moved since the last decision on a settled posture
        self.failing = False        # the last write of the store failed
        self.writes = 0
        self.errors = 0
        self.last_error = None
        self.status = 0
        self.source = None

    def restore(self):
        """The saved posture (array('i'), deci-degrees, every angle inside
        its servo's travel) or None; `status` says which: R_FAST, R_STORE,
        R_EMPTY (nothing was ever written) or R_INVALID (records, none
        valid). Also finds each place's slot to write next. Boot-only code:
        `device.safety.posture_boot` (a board forgets it after the boot)."""
        from device.safety.posture_boot import restore
        return restore(self)

    def trusted(self):
        """After restore(): True if its posture may be commanded at power-up
        (`device.safety.posture_boot.trusted`)."""
        from device.safety.posture_boot import trusted
        return trusted(self)

    def load(self, j, out):
        """Newest valid record of place `j` (0 fast, 1 store) into `out`
        (`device.safety.posture_boot.load`)."""
        from device.safety.posture_boot import load
        return load(self, j, out)

    def booted(self):
        """The boot's reads are done: MicroPython forgets `device.safety.posture_boot`
        (its bytecode is freed at the next collection; a later `restore()`
        compiles it again)."""
        import sys
        if sys.implementation.name == "micropython":
            sys.modules.pop("device.safety.posture_boot", None)
            d = sys.modules.get("device.safety")
            if d is not None and "posture_boot" in d.__dict__:
                delattr(d, "posture_boot")

    def write(self, j, pos, moving=False):
        """Record `pos` in the next slot of place `j` (raises what the
        backend raises; slot and generation move on only after a complete
        write, so the newest valid record is never overwritten). Generation
        0 is only the first record of a place (255 is followed by 1)."""
        g = (self.gen[j] + 1) & 0xFF
        if g == 0 and self.gen[j] > 0:
            g = 1
        encode(self.buf, pos, self.n, g, moving)
        s = self.next[j]
        (self.fast if j == 0 else self.store).save(s, self.buf)
        self.valid[j] = SLOTS if self.gen[j] >= 0 else 1    # the other slot holds the previous one
        self.gen[j] = g
        self.slot[j] = s
        self.next[j] = (s + 1) % SLOTS

    def begin(self, pos):
        """The posture commanded at boot (restored or not): remembered as the
        current one; written to the store at once unless its record is it."""
        for i in range(self.n):
            self.last[i] = pos[i]
        self.still = 0
        self.pending = True
        self._fast(pos)
        d = not self.has_saved
        for i in range(self.n):
            if pos[i] != self.saved[i]:
                d = True
        if d:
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
                    and (not self.failing or self.since >= self.min_windows) \
                    and (self._far(pos, self.moving_dd) or (not self.saved_moving and self._due(pos) == 2)):
                self._save(pos, True)           # mid-movement record; the settled one still follows
            return
        if self.still < self.settle:
            self.still += 1
        if self.pending and self.still >= self.settle:
            due = self._due(pos)
            if due == 0:
                self.pending = False            # nothing to write until the next movement
            elif self.since >= self.min_windows or (due == 2 and not self.failing):
                self.pending = not self._save(pos)

    def ahead(self, prev, pos):
        """Before the pulses from `prev` to `pos` (deci-degrees, Motion): a
        step off a settled record first writes the moving record of `prev`."""
        if self.has_saved and not self.saved_moving and not self.failing:
            s = self.saved
            for i in range(self.n):
                if pos[i] != prev[i] and pos[i] != s[i]:
                    self._save(prev, True)
                    return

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
        if not self.has_saved or self.saved_moving:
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
        try:
            self.write(0, pos)
        except Exception as e:
            if self.errors < _COUNT_MAX:
                self.errors += 1
            self.last_error = e

    def _save(self, pos, moving=False):
        """Write the record of `pos` to the store (`moving`: a mid-movement
        record); False if it failed."""
        self.since = 0
        if self.store is None:
            return True
        try:
            self.write(1, pos, moving)
        except Exception as e:
            if self.errors < _COUNT_MAX:
                self.errors += 1
            self.last_error = e
            self.failing = True
            return False
        for i in range(self.n):
            self.saved[i] = pos[i]
        self.has_saved = True
        self.saved_moving = moving
        self.failing = False
        if self.writes < _COUNT_MAX:
            self.writes += 1
        return True
