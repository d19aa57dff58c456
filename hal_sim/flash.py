"""Simulated posture stores (device.safety.posture's slot-store contract:
`slots`, `load(i)`, `save(i, buf)`), the ones that fail the way real ones
do, and the tools' reader of a store. Not compiled on a board (every name in
device/ costs a qstr there), so it also runs under MicroPython.

- `MemStore`: non-volatile, survives resets and power-off of the simulated
  board, counts writes; `fail = True` makes every write raise OSError.
- `SimRtc`: reset-surviving RAM, lost at `power_off()`.

- `CutStore(model)`: the power is cut at byte `cut_byte` of the write
  number `cut_write` (0-based, counting every `save`): the slot keeps the
  first `cut_byte` bytes of the new record and, after them, per `model`:
  "old" its previous bytes (RAM, or a sector rewritten in place), "erased"
  0xFF (NOR flash: erase, then program), "truncated" nothing (a file
  system that truncated the file first). `save` then raises `PowerCut`
  and the store is `dead` (later writes change nothing) until `revive()`.
- `FullStore`: every write raises OSError(ENOSPC), as a full flash does.
- `read_newest(st, n, out)`: the newest valid record of a store, as the
  board reads it at boot; `is_empty(b)`: an erased or missing slot.
"""

from array import array

from device import hand_config
from device.safety.posture import SLOTS, PostureKeeper, R_STORE

MODELS = ("old", "erased", "truncated")
ENOSPC = 28


def read_newest(st, n, out):
    """The newest valid record of slot store `st` (servo travel of
    device.hand_config) into `out`: (generation, slot), (-1, -1) if none."""
    k = PostureKeeper(n, hand_config, 32000, st, None)
    tmp = array("i", bytes(4 * n))
    if k.load(1, tmp) != R_STORE:
        return -1, -1
    for i in range(n):
        out[i] = tmp[i]
    return k.gen[1], k.slot[1]


def is_empty(b):
    """None, no bytes, or all 0x00 / all 0xFF (erased flash, cleared RAM)."""
    return b is None or len(b) == 0 or bytes(b) in (bytes(len(b)), b"\xff" * len(b))


class MemStore:
    """Simulated non-volatile slot store: survives resets and power-off of
    the simulated board; counts writes (flash wear). `fail = True`: every
    write raises OSError (a full flash)."""

    def __init__(self, slots=SLOTS):
        self.slots = slots
        self.data = [None] * slots
        self.writes = 0
        self.fail = False

    def load(self, i):
        d = self.data[i]
        return None if d is None else bytes(d)

    def save(self, i, buf):
        if self.fail:
            raise OSError(ENOSPC)
        self.data[i] = bytes(buf)
        if self.writes < (1 << 30) - 1:
            self.writes += 1


class SimRtc:
    """Simulated reset-surviving RAM, `slots` slots: kept over a reset, lost
    at power-off (`power_off()`); writes allocation-free once each slot has
    been written."""

    def __init__(self, slots=SLOTS):
        self.slots = slots
        self.data = [None] * slots
        self.writes = 0

    def load(self, i):
        d = self.data[i]
        return None if d is None else bytes(d)

    def save(self, i, buf):
        d = self.data[i]
        if d is None or len(d) != len(buf):
            d = self.data[i] = bytearray(len(buf))
        for j in range(len(buf)):
            d[j] = buf[j]
        if self.writes < (1 << 30) - 1:
            self.writes += 1

    def power_off(self):
        for i in range(self.slots):
            self.data[i] = None


class PowerCut(Exception):
    """The simulated power went away in the middle of a store write."""


class CutStore:
    def __init__(self, model="old", slots=SLOTS):
        if model not in MODELS:
            raise ValueError("model must be one of %s, got %r" % (", ".join(MODELS), model))
        self.model = model
        self.slots = slots
        self.data = [None] * slots
        self.saves = 0              # save calls so far (complete or cut)
        self.writes = 0             # complete writes
        self.cut_write = -1         # the save call the power is cut in (-1: never)
        self.cut_byte = 0           # bytes of it that reach the slot
        self.dead = False
        self.cut_slot = -1          # the slot that was being written at the cut

    def load(self, i):
        d = self.data[i]
        return None if d is None else bytes(d)

    def save(self, i, buf):
        if self.dead:
            raise PowerCut("no power")
        k = self.saves
        self.saves += 1
        new = bytes(buf)
        if k != self.cut_write:
            self.data[i] = new
            self.writes += 1
            return
        c = self.cut_byte
        old = self.data[i]
        if self.model == "truncated":
            torn = new[:c]
        elif self.model == "erased":
            torn = new[:c] + b"\xff" * (len(new) - c)
        else:
            rest = (old or b"")[c:len(new)]
            torn = new[:c] + rest + b"\x00" * (len(new) - c - len(rest))
        self.data[i] = torn
        self.dead = True
        self.cut_slot = i
        raise PowerCut("power cut at byte %d of write %d (slot %d)" % (c, k, i))

    def revive(self):
        """Power back: writes work again, no further cut planned."""
        self.dead = False
        self.cut_write = -1


class FullStore:
    """A store whose every write raises OSError(ENOSPC); reads what `data`
    holds (preset it to a record to model a flash that filled up later)."""

    def __init__(self, slots=SLOTS):
        self.slots = slots
        self.data = [None] * slots
        self.attempts = 0
        self.writes = 0

    def load(self, i):
        d = self.data[i]
        return None if d is None else bytes(d)

    def save(self, i, buf):
        self.attempts += 1
        raise OSError(ENOSPC)
