"""The flash record of the posture (device/posture.py) after a power cut:
a settled posture more than one window's slew step from the record is
written at once, smaller changes keep the 2 s rate limit, a movement gets a
record every POSTURE_MOVING_SAVE_DD, at most one write per settle event plus
one per POSTURE_MOVING_SAVE_DD moved, a failing store is retried at most
once per 2 s, and the whole write path runs allocation-free under
MicroPython's heap_lock."""

from array import array
from pathlib import Path

import pytest

STANDINS = Path(__file__).resolve().parent / "standins"

from device import hand_config as hc  # noqa: E402
from device import posture as PO  # noqa: E402
from device.app import App  # noqa: E402
from device.servo import slew_step_dd  # noqa: E402
from handfakes import FakeHAL, ScriptedClassifier  # noqa: E402
from mpy import run_micropython  # noqa: E402

REST, OPEN, GRASP, CW, CCW = range(5)
HOP_US = 32000
STEP = [slew_step_dd(s, HOP_US) for s in hc.SERVO_SLEW_DDPS]       # 96, 96, 64 deci-degrees
RATE_WINDOWS = hc.POSTURE_SAVE_MIN_S * 1000000 // HOP_US             # 62 windows
SETTLE = hc.POSTURE_SETTLE_WINDOWS
MOVING = hc.POSTURE_MOVING_SAVE_DD                                     # 300: 30 degrees
SETTLED_ONLY = hc.Config(POSTURE_MOVING_SAVE_DD=0)


def keeper(store=None, cfg=hc):
    k = PO.PostureKeeper(3, cfg, HOP_US, store if store is not None else PO.MemStore(), PO.SimRtc())
    k.begin(array("i", hc.SAFE_POSTURE_DD))
    return k


def record(k):
    out = array("i", [0, 0, 0])
    assert PO.decode(k.store.load(), 3, out) >= 0
    return list(out)


def move(k, pos, servo, total_dd, per_window):
    """Move one servo by total_dd at per_window deci-degrees per window."""
    done = 0
    while done < total_dd:
        d = min(per_window, total_dd - done)
        pos[servo] += d
        done += d
        k.update(pos)


def still(k, pos, n):
    for _ in range(n):
        k.update(pos)


def test_the_lag_is_one_window_slew_step_per_servo():
    k = keeper()
    assert list(k.lag_dd) == STEP and STEP == [96, 96, 64]


def test_a_settled_move_beyond_the_slew_step_is_written_as_soon_as_it_settles():
    k = keeper()
    pos = array("i", hc.SAFE_POSTURE_DD)
    assert k.writes == 1                                  # the first-boot record
    move(k, pos, 2, 87, 29)                               # the 8.7 deg wrist move of faults.py, 3 windows
    still(k, pos, SETTLE - 1)
    assert k.writes == 1                                  # not settled yet
    still(k, pos, 1)
    assert k.writes == 2 and record(k) == list(pos)       # settled: written, 11 windows after the last write
    still(k, pos, 3 * RATE_WINDOWS)
    assert k.writes == 2                                  # one write for this settle event


def test_power_cut_after_a_settled_large_move_restores_the_new_posture_within_one_step():
    hal = FakeHAL()
    hal.posture_store = PO.MemStore()
    hal.posture_fast = PO.SimRtc()
    # grasp for a while, then 3 windows of wrist (8.7 deg: more than its 6.4 deg step), then rest
    script = [REST] * 3 + [GRASP] * 12 + [REST] * 4 + [CW] * 3 + [REST] * 30
    app = App(hal, classifier=ScriptedClassifier(bytes(script)))
    app.start()
    wrist0 = app.angles[2]
    while app.windows < 3 + 12 + 4 + 3 + 8 + 8:           # < 2 s after the grasp's record
        app.step()
    assert app.angles[2] - wrist0 > STEP[2]
    assert app.windows < RATE_WINDOWS
    last = list(app.angles)
    hal.posture_fast.power_off()                          # a power cut: the RAM copy is gone
    app2 = App(hal, classifier=ScriptedClassifier(bytes([REST])))
    app2.start()
    assert app2.posture.source == "store"
    for i in range(3):
        assert abs(app2.angles[i] - last[i]) <= STEP[i], (i, list(app2.angles), last)


def test_small_settled_moves_keep_the_rate_limit():
    k = keeper()
    pos = array("i", hc.SAFE_POSTURE_DD)
    move(k, pos, 2, 40, 29)                               # 4 deg: at least 1 deg, within the 6.4 deg step
    still(k, pos, SETTLE + 5)
    assert k.writes == 1                                  # the boot record is < 2 s old: waits
    assert max(abs(pos[i] - record(k)[i]) for i in range(3)) <= STEP[2]
    still(k, pos, RATE_WINDOWS)
    assert k.writes == 2 and record(k) == list(pos)       # written once the 2 s have passed
    move(k, pos, 2, 5, 5)                                 # 0.5 deg: below POSTURE_SAVE_MIN_DD, never written
    still(k, pos, 3 * RATE_WINDOWS)
    assert k.writes == 2


def test_small_moves_that_add_up_beyond_the_step_are_written_at_once():
    k = keeper()
    pos = array("i", hc.SAFE_POSTURE_DD)
    still(k, pos, RATE_WINDOWS)
    w = k.writes
    move(k, pos, 1, 60, 30)                               # 6 deg: within the fingers' 9.6 deg step
    still(k, pos, SETTLE)
    assert k.writes == w + 1                              # rate limit passed: written
    move(k, pos, 1, 60, 30)
    still(k, pos, SETTLE)
    assert k.writes == w + 1                              # 6 deg again, < 2 s later: waits
    move(k, pos, 1, 60, 30)                               # now 12 deg from the record
    still(k, pos, SETTLE)
    assert k.writes == w + 2 and record(k) == list(pos)


@pytest.mark.parametrize("cfg", [hc, SETTLED_ONLY], ids=["default", "no_moving_records"])
def test_writes_per_settle_event_and_lag_over_a_long_mixed_session(cfg):
    """Movements of every size and pause, deterministic: each settled posture
    is within one slew step of the record, every posture within
    POSTURE_MOVING_SAVE_DD of it (if on), and the writes are at most one per
    settle event plus one per POSTURE_MOVING_SAVE_DD moved (the first-boot
    record aside)."""
    k = keeper(cfg=cfg)
    pos = array("i", hc.SAFE_POSTURE_DD)
    seed = 7
    settles = 0
    path_dd = 0
    for _ in range(400):
        seed = (seed * 1103515245 + 12345) & 0x7FFFFFFF
        servo = seed % 3
        total = (seed >> 3) % 1200 + 1                    # 0.1 .. 120 deg
        sign = 1 if (seed >> 12) & 1 else -1
        per = 1 + (seed >> 13) % STEP[servo]
        pause = (seed >> 20) % 40                         # 0 .. 39 still windows (settled from 8)
        lo, hi = hc.SERVO_MIN_DD[servo], hc.SERVO_MAX_DD[servo]
        if not lo <= pos[servo] + sign * total <= hi:
            sign = -sign
        if not lo <= pos[servo] + sign * total <= hi:
            total = 50
        done = 0
        while done < total:
            d = min(per, total - done)
            pos[servo] += sign * d
            done += d
            k.update(pos)
            if cfg.POSTURE_MOVING_SAVE_DD:
                rec = record(k)
                assert max(abs(pos[i] - rec[i]) for i in range(3)) <= MOVING
        path_dd += total
        for j in range(pause):
            k.update(pos)
            if j + 1 == SETTLE:
                settles += 1
            if j + 1 >= SETTLE:
                rec = record(k)
                for i in range(3):
                    assert abs(pos[i] - rec[i]) <= STEP[i], (i, list(pos), rec)
    assert settles > 100
    moving = path_dd // cfg.POSTURE_MOVING_SAVE_DD if cfg.POSTURE_MOVING_SAVE_DD else 0
    assert 1 <= k.writes - 1 <= settles + moving
    if moving:
        assert k.writes - 1 > settles                     # the movements did get records


def test_a_long_movement_gets_a_record_every_30_degrees():
    k = keeper()
    pos = array("i", hc.SAFE_POSTURE_DD)
    still(k, pos, RATE_WINDOWS)
    w = k.writes
    move(k, pos, 2, 900, 29)                              # 90 deg of wrist at full speed, 32 windows
    assert k.writes == w + 2                              # more than 30 deg from the record: at 31.9, 63.8 deg
    assert abs(pos[2] - record(k)[2]) <= MOVING
    k2 = keeper(cfg=SETTLED_ONLY)
    move(k2, array("i", hc.SAFE_POSTURE_DD), 2, 900, 29)
    assert k2.writes == 1                                 # without it: nothing until it settles


def test_power_cut_mid_movement_steps_at_most_the_moving_record_distance():
    hal = FakeHAL()
    hal.posture_store = PO.MemStore()
    hal.posture_fast = PO.SimRtc()
    app = App(hal, classifier=ScriptedClassifier(bytes([REST] * 70 + [CW] * 200)))
    app.start()
    while app.windows < 70 + 25:                          # about 60 deg into a wrist turn
        app.step()
    moved = app.angles[2] - hc.SAFE_POSTURE_DD[2]
    assert moved > 2 * MOVING
    last = list(app.angles)
    hal.posture_fast.power_off()
    app2 = App(hal, classifier=ScriptedClassifier(bytes([REST])))
    app2.start()
    assert app2.posture.source == "store"
    assert max(abs(app2.angles[i] - last[i]) for i in range(3)) <= MOVING


class FailingStore:
    def __init__(self):
        self.attempts = 0

    def load(self):
        return None

    def save(self, buf):
        self.attempts += 1
        raise OSError(28)                                 # ENOSPC


def test_a_failing_store_is_retried_at_most_once_per_rate_limit_and_the_hand_goes_on():
    st = FailingStore()
    k = keeper(st)
    assert st.attempts == 1 and k.errors == 1             # the first-boot record failed
    pos = array("i", hc.SAFE_POSTURE_DD)
    move(k, pos, 2, 300, 29)                              # 30 deg: far beyond the step
    still(k, pos, 5 * RATE_WINDOWS)
    assert 2 <= st.attempts <= 1 + (5 * RATE_WINDOWS + 11) // RATE_WINDOWS + 1
    assert k.errors == st.attempts and isinstance(k.last_error, OSError)


def test_counters_stop_below_2_pow_30():
    k = keeper()
    k.writes = k.errors = (1 << 30) - 1
    k.store.writes = (1 << 30) - 1
    pos = array("i", hc.SAFE_POSTURE_DD)
    move(k, pos, 2, 100, 29)
    still(k, pos, SETTLE)
    assert record(k) == list(pos)                         # written, counters held
    assert k.writes == (1 << 30) - 1 and k.store.writes == (1 << 30) - 1


HEAP = r"""
import micropython
from array import array
from device import hand_config as hc
from device import posture as PO

class RamStore:                     # a store whose save copies into preallocated RAM
    def __init__(self):
        self.d = bytearray(PO.record_len(3))
        self.writes = 0
    def load(self):
        return bytes(self.d)
    def save(self, buf):
        d = self.d
        for i in range(len(buf)):
            d[i] = buf[i]
        self.writes += 1

fast = PO.SimRtc()
fast.write(bytearray(PO.record_len(3)))     # its buffer exists before the heap is locked
st = RamStore()
k = PO.PostureKeeper(3, hc, 32000, st, fast)
pos = array("i", hc.SAFE_POSTURE_DD)
k.begin(pos)
def run(k, pos, n):
    seed = 3
    for _ in range(n):
        seed = (seed * 1103 + 12345) & 0x7FFFF
        if (seed >> 4) % 12 == 0:           # one window in 12 moves a servo by up to 15 deg
            s = seed % 3
            v = pos[s] + (seed >> 6) % 300 - 150
            if hc.SERVO_MIN_DD[s] <= v <= hc.SERVO_MAX_DD[s]:
                pos[s] = v
        k.update(pos)

run(k, pos, 2)
micropython.heap_lock()
try:
    run(k, pos, 600)
finally:
    micropython.heap_unlock()
out = array("i", [0, 0, 0])
print("RESULT", k.writes, st.writes, k.errors, PO.decode(st.load(), 3, out) >= 0)
"""


@pytest.mark.mcu
def test_the_write_path_allocates_nothing_under_heap_lock():
    out = run_micropython(HEAP)
    line = [x for x in out.splitlines() if x.startswith("RESULT")][0].split()
    writes, st_writes, errors, ok = int(line[1]), int(line[2]), int(line[3]), line[4]
    assert writes == st_writes and writes >= 10 and errors == 0 and ok == "True"


def _bench(name):
    import importlib.util
    from mpy import ROOT
    spec = importlib.util.spec_from_file_location("bench_" + name, ROOT / "benchmarks" / (name + ".py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("name,argv,text", [
    ("posture_wear", ["--seeds", "5-1"], "--seeds"),
    ("posture_wear", ["--lfs-saves", "-3"], "--lfs-saves"),
    ("posture_wear", ["--hours-per-day", "25"], "--hours-per-day"),
    ("faults", ["--subject", "7"], "--subject"),
    ("faults", ["--rule", "older"], "--rule"),
])
def test_benchmark_command_line_mistakes_are_one_line_and_exit_2(name, argv, text, capsys):
    with pytest.raises(SystemExit) as e:
        _bench(name).main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2 and text in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_posture_wear_old_and_new_rule_on_one_session():
    """The benchmark's three keepers see the same session: the new rules'
    settled posture is never more than a slew step from its record, the old
    rule's is (the scripted movements settle < 2 s after a write); at most one
    write per settle event without mid-movement records; with them every
    posture is within 30 degrees of the record."""
    from hal_sim.session import load_weights
    from hal_sim.subjects import DEFAULT_SUBJECT
    r = _bench("posture_wear").session(load_weights(), DEFAULT_SUBJECT, 1)     # the weights' subject
    assert r["settle_events"] >= 5
    for k in ("old", "settled"):
        assert 1 <= r[k]["writes"] <= r["settle_events"] and r[k]["errors"] == 0
    assert r["new"]["writes"] > r["settled"]["writes"] and r["new"]["errors"] == 0
    for k in ("settled", "new"):
        assert all(d <= s / 10.0 for d, s in zip(r[k]["max_settled_lag_deg"], STEP))
    assert any(d > s / 10.0 for d, s in zip(r["old"]["max_settled_lag_deg"], STEP))
    assert max(r["new"]["max_lag_deg"]) <= MOVING / 10.0 < max(r["settled"]["max_lag_deg"])


@pytest.mark.parametrize("value", [-1, 50, 1801, 1.5])
def test_a_bad_moving_record_distance_is_refused_naming_the_field(value):
    with pytest.raises(ValueError, match="POSTURE_MOVING_SAVE_DD"):
        hc.check(hc.Config(POSTURE_MOVING_SAVE_DD=value))


@pytest.mark.parametrize("value", [0, 100, 300, 1800])
def test_moving_record_distances_in_range_are_accepted(value):
    hc.check(hc.Config(POSTURE_MOVING_SAVE_DD=value))


def test_a_hil_run_on_the_board_keeps_the_records_of_the_posture_it_drives():
    """HIL on a board configured to let it drive its own servos
    (HIL_DRIVES_SERVOS = 1): the board's RAM copy and flash record follow the
    HIL app's posture, so a reset or a power cut during or right after the
    run restores where the servos are."""
    from hal_sim.faults import HilHost, SimBoard, SimLink
    from hal_sim.session import load_weights
    from hal_sim.world import World
    from device import frames as F
    world = World(seed=4)
    world.set_gesture("open")                             # the user's first movement: live
    sb = SimBoard(world, load_weights(), cfg=hc.Config(HIL_DRIVES_SERVOS=1))
    sb.link = SimLink(world, 64)
    sb.boot()
    sb.run_windows(30)
    assert sb.app.servos.started
    world.set_gesture("rest")
    sb.run_windows(70)                                    # the record is > 2 s old
    before = list(sb.app.angles)
    host = World(seed=8)
    host.set_gesture("grasp")                            # the host's subject grasps
    sb.link.host = HilHost(host, sb.world, 64, 60)
    sb.link.send(F.C_SET_MODE, bytes([F.MODE_HIL]))
    sb.step()                                            # the whole HIL run, then the host vanishes
    now = list(sb.app.angles)
    assert max(abs(a - b) for a, b in zip(now, before)) > 2 * STEP[1]
    fast = array("i", [0, 0, 0])
    assert PO.decode(sb.hal.posture_fast.read(), 3, fast) >= 0 and list(fast) == now
    rec = array("i", [0, 0, 0])
    assert PO.decode(sb.hal.posture_store.load(), 3, rec) >= 0
    assert max(abs(rec[i] - now[i]) for i in range(3)) <= MOVING
    sb.reset(0.5, power_off=True)                         # a power cut: the flash record
    assert max(abs(sb.app.angles[i] - now[i]) for i in range(3)) <= MOVING


LFS_CUTS = r"""
import os, vfs
from array import array
from device.posture import FileStore, decode, encode, on_littlefs, record_len


class Flash:
    # rp2.Flash's block protocol on RAM; after `cut` block operations the power is gone
    def __init__(self, bs, n):
        self.bs = bs
        self.n = n
        self.mv = memoryview(bytearray(b"\xff" * (bs * n)))
        self.ops = 0
        self.cut = -1
        self.ff = b"\xff" * bs

    def live(self):
        self.ops += 1
        return self.cut < 0 or self.ops <= self.cut

    def readblocks(self, b, buf, off=0):
        a = b * self.bs + off
        buf[:] = self.mv[a:a + len(buf)]

    def writeblocks(self, b, buf, off=None):
        if off is None:
            for i in range(len(buf) // self.bs):
                self.ioctl(6, b + i)
            off = 0
        if self.live():
            a = b * self.bs + off
            self.mv[a:a + len(buf)] = buf

    def ioctl(self, op, arg):
        if op == 4:
            return self.n
        if op == 5:
            return self.bs
        if op == 6 and self.live():
            a = arg * self.bs
            self.mv[a:a + self.bs] = self.ff
        return 0


def mount(dev):
    vfs.mount(vfs.VfsLfs2(dev, progsize=256), "/f")


print("POSIX", on_littlefs("posture.bin"))
for in_place in (None, False):
    dev = Flash(4096, 24)
    vfs.VfsLfs2.mkfs(dev, progsize=256)
    mount(dev)
    st = FileStore("/f/posture.bin", in_place=in_place)
    buf = bytearray(record_len(3))
    out = array("i", [0, 0, 0])
    cuts = old = new = bad = 0
    for k in range(1, 41):
        encode(buf, [k, 600, 900], 3, k)
        snap = bytes(dev.mv)                    # the flash before this record
        dev.ops = 0
        st.save(buf)
        total = dev.ops                         # block operations of one record
        for c in range(total + 1):
            vfs.umount("/f")
            dev.mv[:] = snap
            dev.ops = 0
            dev.cut = c                         # power lost after c operations of the record
            mount(dev)
            try:
                st.save(buf)
            except OSError:
                pass
            vfs.umount("/f")
            dev.cut = -1
            mount(dev)                          # power back: what is on the flash
            g = decode(st.load(), 3, out)
            cuts += 1
            if g == k and list(out) == [k, 600, 900]:
                new += 1
            elif g == k - 1 or (k == 1 and g < 0):
                old += 1
            else:
                bad += 1
        vfs.umount("/f")
        dev.mv[:] = snap
        dev.ops = 0
        mount(dev)
        st.save(buf)
    print("MODE", int(st.in_place), cuts, old, new, bad)
    vfs.umount("/f")
"""


@pytest.mark.mcu(targets=("unix-x64",))
def test_a_power_cut_at_any_flash_operation_of_a_record_leaves_the_old_or_the_new_one():
    """The real MicroPython LittleFS (rp2's progsize 256): FileStore writes in
    place there (committed at close), or with temp + rename when told; the
    power lost after every block operation of 40 records in turn, remounted:
    the record read back is the previous or the new one, never corrupt."""
    out = run_micropython(LFS_CUTS)
    assert "POSIX False" in out                               # the unix port's own files: not LittleFS
    modes = {}
    for line in out.splitlines():
        if line.startswith("MODE"):
            m, cuts, old, new, bad = (int(x) for x in line.split()[1:])
            modes[m] = (cuts, old, new, bad)
    assert set(modes) == {0, 1}                               # in place on LittleFS by default
    for m, (cuts, old, new, bad) in modes.items():
        assert bad == 0 and cuts >= 80 and old >= 40 and new >= 40, (m, modes[m])
    assert modes[0][0] > modes[1][0]                          # rename: more flash operations per record


def test_file_store_in_place_writes_no_temporary_file(tmp_path):
    path = str(tmp_path / "posture.bin")
    assert PO.FileStore(path).in_place is False               # CPython: not LittleFS, temp + rename
    st = PO.FileStore(path, in_place=True)
    buf = bytearray(PO.record_len(3))
    PO.encode(buf, [700, 800, 900], 3, 5)
    st.save(buf)
    out = array("i", [0, 0, 0])
    assert PO.decode(st.load(), 3, out) == 5 and list(out) == [700, 800, 900]
    assert not (tmp_path / "posture.bin.tmp").exists() and st.writes == 1


def test_posture_wear_command_prints_its_figures(capsys):
    import json
    assert _bench("posture_wear").main(["--subjects", "1", "--seeds", "1", "--lfs-saves", "300", "--json"]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(res["total"]) == {"old", "settled", "new"} and res["settle_events"] >= 5
    lfs = res["lfs"]
    assert lfs["saves"] == 300 and 0 < lfs["erases"] < lfs["rename"]["erases"]   # in place: fewer erases
    for k in ("old", "settled", "new"):
        assert lfs[k]["years"] > lfs[k]["years_rename"] > 0 and lfs[k]["nvm_days"] > 0
