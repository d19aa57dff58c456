"""The two-slot posture store (device/safety/posture.py) against power cuts at every
byte of every write (hal_sim.flash.CutStore, three tear models), a full
flash (hal_sim.flash.FullStore), records that must be rejected, and the
board backends (FileStore, NvmStore, ScratchRam, RtcRam)."""

from array import array

import pytest

from device import hand_config as hc
from device.safety import posture as PO
from hal_sim import flash as FL
from device.link import frames as F
from device.app import App
from device.hand.servo import slew_step_dd
from device.link.stream_mode import send_state
from host import protocol
from hal_sim.flash import MODELS, CutStore, FullStore, PowerCut
from handfakes import FakeHAL, ScriptedClassifier
from linkwire import Wire, decode_frames

REST, OPEN, GRASP, CW, CCW = range(5)
HOP_US = 32000
N = PO.record_len(3)
STEP = [slew_step_dd(s, HOP_US) for s in hc.SERVO_SLEW_DDPS]
MOVING = hc.POSTURE_MOVING_SAVE_DD
LO, HI = hc.SERVO_MIN_DD, hc.SERVO_MAX_DD


def rec(pos, gen, n=3, version=None):
    b = bytearray(PO.record_len(n))
    PO.encode(b, pos, n, gen)
    if version is not None:
        b[2] = version
        from device.link.frames import crc32_into
        crc32_into(b, 0, len(b) - 4, b, len(b) - 4)
    return bytes(b)


def keeper(store, fast=None):
    return PO.PostureKeeper(3, hc, HOP_US, store, fast)


# --- restore(): what it returns and why ---------------------------------------

def test_first_boot_is_empty_and_garbage_is_invalid_both_none():
    st = FL.MemStore()
    k = keeper(st, FL.SimRtc())
    assert k.restore() is None and k.status == PO.R_EMPTY
    st.data[0] = b"\xff" * N                      # erased flash: still empty
    st.data[1] = b"\x00" * N
    k = keeper(st)
    assert k.restore() is None and k.status == PO.R_EMPTY
    st.data[1] = b"MH\x02\x03 garbage 1234"
    k = keeper(st)
    assert k.restore() is None and k.status == PO.R_INVALID


def test_an_erased_byte_in_place_of_a_zero_byte_is_caught():
    """0x00 -> 0xFF (a byte left erased by a torn flash write): a Fletcher-16
    sum mod 255 cannot see it, the CRC-32 does."""
    buf = bytearray(PO.record_len(3))
    PO.encode(buf, [768, 600, 900], 3, 5)              # 768 = 0x0300: its low byte is 0x00
    out = array("i", [0, 0, 0])
    assert PO.decode(bytes(buf), 3, out) == 5
    assert buf[4] == 0x00
    buf[4] = 0xFF                                      # would read as 1023 deci-degrees
    assert PO.decode(bytes(buf), 3, out) == -1


@pytest.mark.parametrize("bad", [
    rec([0, 600, 900], 1),                         # thumb below its travel (100)
    rec([600, 1790, 900], 1),                      # fingers above theirs (1700)
    rec([600, 600, 900, 900], 1, n=4),             # another servo count
    rec([600, 600, 900], 1, version=1),            # another format, valid CRC
], ids=["below", "above", "servo_count", "version"])
def test_a_record_of_another_format_or_outside_the_travel_is_rejected_not_clamped(bad):
    st = FL.MemStore()
    st.data[0] = bad
    k = keeper(st)
    assert k.restore() is None and k.status == PO.R_INVALID
    st.data[1] = rec([700, 800, 900], 9)           # a valid record in the other slot wins
    k = keeper(st)
    assert list(k.restore()) == [700, 800, 900] and k.status == PO.R_STORE and k.source == "store"


def test_the_newest_generation_wins_across_the_u8_wrap():
    st = FL.MemStore()
    k = keeper(st)
    k.restore()
    out = array("i", [0, 0, 0])
    for g in range(600):
        pos = array("i", [100 + g % 1400, 600, 900])
        assert k._save(pos)
        gen = g if g < 256 else 1 + (g - 256) % 255        # generation 0 only for the first record
        assert FL.read_newest(st, 3, out)[0] == gen and list(out) == list(pos)
        k2 = keeper(st)
        assert list(k2.restore()) == list(pos)


# --- power cut at any byte -----------------------------------------------------

def settle_session(k, moves):
    """Each move: one servo to a new angle, then still until settled; returns
    the postures written to the store, in order."""
    pos = array("i", hc.SAFE_POSTURE_DD)
    k.begin(pos)
    written = [list(pos)] if k.writes else []
    for servo, angle in moves:
        while pos[servo] != angle:
            d = angle - pos[servo]
            pos[servo] += max(-STEP[servo], min(STEP[servo], d))
            w = k.writes
            k.update(pos)
            if k.writes != w:
                written.append(list(pos))
            if k.store.dead:
                return written, list(pos)
        for _ in range(hc.POSTURE_SETTLE_WINDOWS + 70):
            w = k.writes
            k.update(pos)
            if k.writes != w:
                written.append(list(pos))
            if k.store.dead:
                return written, list(pos)
    return written, list(pos)


MOVES = [(1, 1650), (2, 1500), (1, 700), (0, 1200), (2, 300)]


@pytest.mark.parametrize("model", MODELS)
def test_a_cut_at_any_byte_of_any_write_leaves_the_previous_record(model):
    clean = CutStore(model)
    all_written, _ = settle_session(keeper(clean), MOVES)
    assert len(all_written) >= 8
    cuts = 0
    for w in range(len(all_written)):
        for c in range(N):
            st = CutStore(model)
            st.cut_write = w
            st.cut_byte = c
            written, _ = settle_session(keeper(st), MOVES)
            assert st.dead and written == all_written[:w]
            st.revive()
            k = keeper(st)
            got = k.restore()
            if w == 0:
                assert got is None and k.status in (PO.R_EMPTY, PO.R_INVALID)
            else:
                # the torn bytes can happen to complete the record (its last CRC byte 0xFF, "erased")
                t = array("i", [0, 0, 0])
                whole = PO.decode(st.data[st.cut_slot], 3, t) >= 0 and list(t) == all_written[w]
                assert k.status == PO.R_STORE and list(got) == all_written[w - (0 if whole else 1)], (model, w, c)
            cuts += 1
    assert cuts == len(all_written) * N


def grasp_app(hal, script):
    return App(hal, classifier=ScriptedClassifier(bytes(script)))


GRASP_SCRIPT = [REST] * 70 + [GRASP] * 30 + [REST] * 80 + [CW] * 20 + [REST] * 80


def test_a_cut_during_any_store_write_of_a_grasp_leaves_the_servos_limp_or_within_a_step():
    """Every byte of every store write of a session (grasp, rest, wrist turn,
    rest) cut in turn, then power back (RAM lost): the previous record is
    read, within POSTURE_MOVING_SAVE_DD + one slew step of the posture
    commanded at the cut; the torn slot marks it stale, so the power-up
    commands it only within one slew step of the cut posture, else boots
    limp (device.safety.posture, "Stale"). The write after the grasp is among them."""
    def seeded():
        st = CutStore("erased")
        st.data = [rec(list(hc.SAFE_POSTURE_DD), 1), rec(list(hc.SAFE_POSTURE_DD), 2)]   # a settled record
        return st
    hal = FakeHAL()
    hal.posture_store = seeded()
    hal.posture_fast = FL.SimRtc()
    app = grasp_app(hal, GRASP_SCRIPT)
    app.start()
    assert app.servos.started and hal.posture_store.saves == 1     # live; the power-up write
    records = [(0, list(app.angles)), (0, list(app.angles))]       # the seeded record, write 0
    while app.windows < len(GRASP_SCRIPT):
        w = hal.posture_store.writes
        app.step()
        if hal.posture_store.writes != w:
            records.append((app.windows, list(app.posture.saved)))     # the write-ahead's: before the step
    closed = max(r[1][1] for r in records)
    assert closed - hc.SAFE_POSTURE_DD[1] > 2 * MOVING        # the fingers closed > 60 degrees
    settle_after_grasp = [i for i, r in enumerate(records) if r[1][1] == closed][0]
    assert settle_after_grasp > 0
    worst = [0, 0, 0]
    for w in range(1, len(records)):
        for c in (0, 1, 5, N - 5, N - 1):
            hal = FakeHAL()
            hal.posture_store = seeded()
            hal.posture_store.cut_write = w - 1          # save w - 1 made records[w]
            hal.posture_store.cut_byte = c
            hal.posture_fast = FL.SimRtc()
            app = grasp_app(hal, GRASP_SCRIPT)
            app.start()
            while not hal.posture_store.dead:
                app.step()
            at_cut = list(app.angles)
            assert app.posture.failing and not app.hold     # the cut write looked like a failure
            hal.posture_fast.power_off()
            hal.posture_store.revive()
            app2 = grasp_app(hal, [REST])
            app2.start()
            assert app2.posture.status == PO.R_STORE
            assert list(app2.posture.restored) == records[w - 1][1], (w, c)
            for i in range(3):
                d = abs(app2.posture.restored[i] - at_cut[i])
                assert d <= MOVING + STEP[i], (w, c, i, d)
                worst[i] = max(worst[i], d)
                if app2.servos.started:
                    assert abs(app2.angles[i] - at_cut[i]) <= STEP[i], (w, c, i)
    assert max(worst) > STEP[1]             # the bound is needed: a cut mid-write is more than one step


@pytest.mark.parametrize("model", ["old", "erased"])
def test_a_reset_tearing_the_ram_copy_restores_the_window_before(model):
    """RAM (`fast`) written every window of movement: a reset at any byte of
    such a write restores the previous window's posture (one slew step)."""
    for c in range(N):
        hal = FakeHAL()
        hal.posture_store = FL.MemStore()
        hal.posture_fast = CutStore(model)
        app = grasp_app(hal, [REST] * 5 + [GRASP] * 40)
        app.start()
        while app.windows < 5 + 12:
            app.step()
        hal.posture_fast.cut_write = hal.posture_fast.saves   # the next RAM write
        hal.posture_fast.cut_byte = c
        before = list(app.angles)
        while not hal.posture_fast.dead:
            app.step()
        at_cut = list(app.angles)
        assert at_cut != before
        hal.posture_fast.revive()
        app2 = grasp_app(hal, [REST])                    # reset: RAM kept, torn
        app2.start()
        assert app2.posture.source == "fast" and list(app2.angles) == before, c
        assert all(abs(at_cut[i] - before[i]) <= STEP[i] for i in range(3))


# --- a full flash ----------------------------------------------------------------

def last_state(link):
    st = None
    for t, p in decode_frames(link.out, link.nout):
        if t == F.T_STATE:
            st = protocol.parse_state(p, 0, len(p))
    return st


def test_a_full_flash_is_a_visible_fault_that_does_not_move_the_hand_and_keeps_the_old_record():
    """A flash that filled up while the hand worked: its record may be behind
    the servos, so a power-up that cannot write the store boots limp (as a
    boot without a record: the twin) and goes live at that record's posture
    at the first movement, shows the fault, keeps the record."""
    hal = FakeHAL()
    full = FullStore()
    full.data[1] = rec([600, 600, 1200], 40)      # written before the flash filled up
    hal.posture_store = full
    hal.posture_fast = FL.SimRtc()
    codes = []
    status = hal.status

    def spy(code):
        codes.append(code)
        status(code)
    hal.status = spy
    app = grasp_app(hal, [REST] * 10 + [CW] * 20 + [REST] * 200)
    app.start()
    assert app.posture.status == PO.R_STORE and list(app.posture.restored) == [600, 600, 1200]
    assert not app.servos.started                               # limp: the record may be behind
    twin = FakeHAL()
    twin.posture_store = FL.MemStore()                        # no record: a limp boot
    twin.posture_fast = FL.SimRtc()
    twin_app = grasp_app(twin, [REST] * 10 + [CW] * 20 + [REST] * 200)
    twin_app.start()
    twin_app.motion.start(None, [600, 600, 1200])             # limp, live at the record's posture
    for t in range(1, 200):
        while app.windows < t:
            app.step()
        while twin_app.windows < t:
            twin_app.step()
        assert list(app.angles) == list(twin_app.angles)       # the fault moves nothing
        assert app.hold == twin_app.hold
    assert app.posture.failing and app.posture.errors >= 2 and full.attempts == app.posture.errors
    assert not twin_app.posture.failing
    assert app.angles[2] > 1200                                 # the hand worked on
    assert app.posture.source == "store"
    assert 5 in codes and codes.count(5) >= 2                   # the store-fault blink (LED off phases)
    link = Wire()
    enc = F.Encoder()
    send_state(link, enc, app, 0, app.decision)
    assert last_state(link)["store_fault"] == 1
    link = Wire()
    send_state(link, enc, twin_app, 0, twin_app.decision)
    assert last_state(link)["store_fault"] == 0
    hal.posture_fast.power_off()                                # power cut: the old record, not a first boot
    app2 = grasp_app(hal, [REST])
    app2.start()
    assert app2.posture.status == PO.R_STORE and list(app2.posture.restored) == [600, 600, 1200]
    assert not app2.servos.started                            # still full: limp again


def test_a_failed_write_never_overwrites_the_newest_valid_slot():
    class Flaky(FL.MemStore):
        def __init__(self):
            super().__init__()
            self.calls = []
            self.fail_at = {2, 3, 4}

        def save(self, i, buf):
            self.calls.append(i)
            if len(self.calls) - 1 in self.fail_at:
                raise OSError(5)
            super().save(i, buf)
    st = Flaky()
    k = keeper(st)
    k.restore()
    out = array("i", [0, 0, 0])
    for j in range(8):
        pos = array("i", [200 + 10 * j, 600, 900])
        ok = k._save(pos)
        assert ok == (j not in st.fail_at)
        assert k.failing == (not ok)
        g, slot = FL.read_newest(st, 3, out)
        assert st.calls[-1] != slot or ok               # a failing write went to the other slot
    assert st.calls == [0, 1, 0, 0, 0, 0, 1, 0]


# --- board backends (the board HAL modules import machine / CircuitPython modules:
# run under micropython with the stand-ins) ------------------------------------------

BACKENDS = r"""
from array import array
from device import hand_config as hc
from device.safety import posture as PO
from hal_sim import flash as FL
from boards.circuitpython.hal import NvmStore
import machine
machine.configure("esp32")
from boards.esp32.hal import RtcRam


class PowerCut(Exception):
    pass


def rec(pos, gen):
    b = bytearray(PO.record_len(3))
    PO.encode(b, pos, 3, gen)
    return b


class EraseUnitNvm:
    # microcontroller.nvm as flash emulation: a slice write erases and rewrites
    # every `unit` it touches; `cut_after` bytes programmed after the erase, then no power
    def __init__(self, size, unit):
        self.b = bytearray(b"\xff" * size)
        self.unit = unit
        self.cut_after = -1

    def __len__(self):
        return len(self.b)

    def __getitem__(self, s):
        return self.b[s]

    def __setitem__(self, s, v):
        start = s.start
        u0 = start // self.unit * self.unit
        u1 = ((start + len(v) - 1) // self.unit + 1) * self.unit
        image = bytearray(self.b[u0:u1])
        image[start - u0:start - u0 + len(v)] = v
        self.b[u0:u1] = b"\xff" * (u1 - u0)
        n = len(image) if self.cut_after < 0 else self.cut_after
        self.b[u0:u0 + n] = image[:n]
        if self.cut_after >= 0:
            raise PowerCut()


for unit in (256, 8192):
    lost = wrong = runs = 0
    for c in range(0, 8192, 61):
        nvm = EraseUnitNvm(8192, unit)
        st = NvmStore(nvm)
        st.save(0, rec([600, 600, 900], 1))
        nvm.cut_after = c
        try:
            st.save(1, rec([610, 600, 900], 2))
        except PowerCut:
            pass
        nvm.cut_after = -1
        k = PO.PostureKeeper(3, hc, 32000, st, None)
        got = k.restore()
        runs += 1
        if got is None:
            lost += 1
            wrong += k.status not in (PO.R_EMPTY, PO.R_INVALID)
        elif list(got) not in ([600, 600, 900], [610, 600, 900]):
            wrong += 1
    print("NVM", unit, runs, lost, wrong)


class Rtc:
    def __init__(self):
        self.m = b""

    def memory(self, b=None):
        if b is None:
            return self.m
        self.m = bytes(b)


rtc = Rtc()
ram = RtcRam(rtc)
print("RTC0", ram.load(0), ram.load(1))
r7 = rec([600, 600, 900], 7)
rtc.memory = lambda b=None: None               # the port's write: a copy, no allocation
import micropython
micropython.heap_lock()
try:
    ram.save(0, r7)
finally:
    micropython.heap_unlock()
del rtc.memory
ram.save(0, r7)
ram = RtcRam(rtc)                   # a reset: a new HAL on the same RTC memory
ram.save(1, rec([620, 600, 900], 8))
out = array("i", [0, 0, 0])
print("RTC1", FL.read_newest(ram, 3, out), list(out), PO.decode(ram.load(0), 3, out))
"""


@pytest.mark.mcu(targets=("unix-x64",))
def test_board_backends_nvm_erase_units_and_esp32_rtc_slots():
    """CircuitPython NvmStore on halves of an 8 KB nvm: with 256-byte erase
    units each slot has its own and a cut at any byte keeps the other slot;
    where the whole nvm is one unit (SAMD51) a cut during the erase can lose
    both, and restore() then says so (None, R_EMPTY/R_INVALID), never
    another posture. ESP32 RtcRam: a new HAL after a reset keeps the slot it
    does not write."""
    from mpy import run_micropython
    from pathlib import Path
    out = run_micropython(BACKENDS, extra_path=[Path(__file__).resolve().parent / "standins"])
    nvm = {int(x.split()[1]): [int(v) for v in x.split()[2:]] for x in out.splitlines() if x.startswith("NVM")}
    assert nvm[256][0] > 100 and nvm[256][1] == 0 and nvm[256][2] == 0
    assert nvm[8192][1] > 0 and nvm[8192][2] == 0
    assert "RTC0 None None" in out and "RTC1 (8, 1) [620, 600, 900] 7" in out
