"""The flash record of the posture (device/safety/posture.py) after a power cut:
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
from device.safety import posture as PO  # noqa: E402
from hal_sim import flash as FL  # noqa: E402
from device.app import App  # noqa: E402
from device.hand.servo import slew_step_dd  # noqa: E402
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
    k = PO.PostureKeeper(3, cfg, HOP_US, store if store is not None else FL.MemStore(), FL.SimRtc())
    k.begin(array("i", hc.SAFE_POSTURE_DD))
    return k


def record(k):
    out = array("i", [0, 0, 0])
    assert FL.read_newest(k.store, 3, out)[0] >= 0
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
    assert k.writes == 2 and k.saved_moving               # beyond a slew step: the mid-movement marker
    still(k, pos, SETTLE - 1)
    assert k.writes == 2                                  # not settled yet
    still(k, pos, 1)
    assert k.writes == 3 and record(k) == list(pos)       # settled: written
    assert not k.saved_moving
    still(k, pos, 3 * RATE_WINDOWS)
    assert k.writes == 3                                  # one write for this settle event


def test_power_cut_after_a_settled_large_move_restores_the_new_posture_within_one_step():
    hal = FakeHAL()
    hal.posture_store = FL.MemStore()
    hal.posture_fast = FL.SimRtc()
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
    assert k.writes == w + 2 and k.saved_moving           # beyond the step: the mid-movement marker
    still(k, pos, SETTLE)
    assert k.writes == w + 3 and record(k) == list(pos)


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
    assert k.writes == w + 3                              # beyond one step (the marker), then each 30 deg from it
    assert abs(pos[2] - record(k)[2]) <= MOVING
    k2 = keeper(cfg=SETTLED_ONLY)
    move(k2, array("i", hc.SAFE_POSTURE_DD), 2, 900, 29)
    assert k2.writes == 1                                 # without it: nothing until it settles


def test_power_cut_mid_movement_leaves_the_servos_limp():
    """The store's record during a movement is a mid-movement one (up to
    POSTURE_MOVING_SAVE_DD behind the servos): a power cut then boots limp
    (no pulse, nothing commanded) instead of stepping the hand back to it."""
    hal = FakeHAL()
    hal.posture_store = FL.MemStore()
    hal.posture_fast = FL.SimRtc()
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
    assert app2.posture.source == "store" and app2.posture.stale
    assert max(abs(app2.posture.restored[i] - last[i]) for i in range(3)) <= MOVING
    assert not app2.servos.started                       # limp: the record is not commanded


class FailingStore:
    def __init__(self):
        self.attempts = 0

    slots = 2

    def load(self, i):
        return None

    def save(self, i, buf):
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
from device.safety import posture as PO
from handfakes import RamStore

fast = RamStore(PO.record_len(3))   # the reset-surviving RAM: the same kind of store
st = RamStore(PO.record_len(3))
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
print("RESULT", k.writes, st.writes, k.errors, k.load(1, out) == PO.R_STORE, fast.writes)
"""


@pytest.mark.mcu
def test_the_write_path_allocates_nothing_under_heap_lock():
    out = run_micropython(HEAP, extra_path=[STANDINS])
    line = [x for x in out.splitlines() if x.startswith("RESULT")][0].split()
    writes, st_writes, errors, ok, fast = int(line[1]), int(line[2]), int(line[3]), line[4], int(line[5])
    assert writes == st_writes and writes >= 10 and errors == 0 and ok == "True" and fast > writes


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
    from device.link import frames as F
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
    assert FL.read_newest(sb.hal.posture_fast, 3, fast)[0] >= 0 and list(fast) == now
    rec = array("i", [0, 0, 0])
    assert FL.read_newest(sb.hal.posture_store, 3, rec)[0] >= 0
    assert max(abs(rec[i] - now[i]) for i in range(3)) <= MOVING
    sb.reset(0.5, power_off=True)                         # a power cut: the flash record
    assert max(abs(sb.app.angles[i] - now[i]) for i in range(3)) <= MOVING


FS_CUTS = r"""
import os, vfs
from array import array
from device.safety.posture import FileStore, encode, record_len
from hal_sim.flash import read_newest


class Flash:
    # a block device on RAM (rp2.Flash's protocol); after `cut` block operations the power is gone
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
            if self.bs == 4096:             # NOR flash (LittleFS): erase before programming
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


def mount(dev, kind):
    vfs.mount(vfs.VfsLfs2(dev, progsize=256) if kind == "lfs" else vfs.VfsFat(dev), "/f")


for kind in ("lfs", "fat"):
    dev = Flash(4096, 24) if kind == "lfs" else Flash(512, 256)
    if kind == "lfs":
        vfs.VfsLfs2.mkfs(dev, progsize=256)
    else:
        vfs.VfsFat.mkfs(dev)
    mount(dev, kind)
    st = FileStore("/f/posture")
    buf = bytearray(record_len(3))
    out = array("i", [0, 0, 0])
    cuts = old = new = bad = 0
    for k in range(1, 41):
        slot = (k - 1) % 2
        encode(buf, [k + 100, 600, 900], 3, k)
        snap = bytes(dev.mv)                    # the flash before this record
        dev.ops = 0
        st.save(slot, buf)
        total = dev.ops                         # block operations of one record
        for c in range(total + 1):
            vfs.umount("/f")
            dev.mv[:] = snap
            dev.ops = 0
            dev.cut = c                         # power lost after c operations of the record
            mount(dev, kind)
            try:
                st.save(slot, buf)
            except OSError:
                pass
            try:
                vfs.umount("/f")
            except OSError:
                pass
            dev.cut = -1
            mount(dev, kind)                    # power back: what is on the flash
            g, _ = read_newest(st, 3, out)
            cuts += 1
            if g == k and list(out) == [k + 100, 600, 900]:
                new += 1
            elif (g == k - 1 and list(out) == [k + 99, 600, 900]) or (k == 1 and g < 0):
                old += 1
            else:
                bad += 1
        vfs.umount("/f")
        dev.mv[:] = snap
        dev.ops = 0
        mount(dev, kind)
        st.save(slot, buf)
    print("FS", kind, cuts, old, new, bad)
    vfs.umount("/f")
"""


@pytest.mark.mcu(targets=("unix-x64",))
def test_a_power_cut_at_any_block_operation_of_a_record_leaves_the_old_or_the_new_one():
    """The real MicroPython LittleFS (rp2's progsize 256) and FAT (no
    atomic rename), FileStore's two slot files: the power lost after every
    block operation of 40 records in turn, remounted: the newest valid
    record is the previous or the new one, never another or none."""
    out = run_micropython(FS_CUTS)
    kinds = {}
    for line in out.splitlines():
        if line.startswith("FS "):
            kind, cuts, old, new, bad = line.split()[1:]
            kinds[kind] = (int(cuts), int(old), int(new), int(bad))
    assert set(kinds) == {"lfs", "fat"}
    for kind, (cuts, old, new, bad) in kinds.items():
        assert bad == 0 and cuts >= 80 and old >= 40 and new >= 40, (kind, kinds[kind])


def test_file_store_writes_its_slots_in_place_with_no_temporary_file(tmp_path):
    base = str(tmp_path / "posture")
    st = PO.FileStore(base)
    assert st.slots == 2 and st.load(0) is None and st.load(1) is None
    buf = bytearray(PO.record_len(3))
    PO.encode(buf, [700, 800, 900], 3, 5)
    st.save(1, buf)
    PO.encode(buf, [710, 800, 900], 3, 6)
    st.save(0, buf)
    out = array("i", [0, 0, 0])
    assert FL.read_newest(st, 3, out) == (6, 0) and list(out) == [710, 800, 900]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["posture.0", "posture.1"] and st.writes == 2


def test_posture_wear_command_prints_its_figures(capsys):
    import json
    assert _bench("posture_wear").main(["--subjects", "1", "--seeds", "1", "--lfs-saves", "300", "--json"]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(res["total"]) == {"old", "settled", "new"} and res["settle_events"] >= 5
    lfs = res["lfs"]
    assert lfs["saves"] == 300 and 0 < lfs["erases"] < lfs["rename"]["erases"]   # in place: fewer erases
    for k in ("old", "settled", "new"):
        assert lfs[k]["years"] > lfs[k]["years_rename"] > 0 and lfs[k]["nvm_days"] > 0


FAT_TWO_CUTS = r"""
import os, vfs
from array import array
from device.safety import posture as PO
from hal_sim import flash as FL


class Disk:
    # 512-byte sectors on RAM; after `cut` sector writes the power is gone
    def __init__(self, n):
        self.mv = memoryview(bytearray(512 * n))
        self.n = n
        self.ops = 0
        self.cut = -1

    def readblocks(self, b, buf, off=0):
        a = b * 512 + off
        buf[:] = self.mv[a:a + len(buf)]

    def writeblocks(self, b, buf, off=0):
        self.ops += 1
        if self.cut < 0 or self.ops <= self.cut:
            a = b * 512 + off
            self.mv[a:a + len(buf)] = buf

    def ioctl(self, op, arg):
        if op == 4:
            return self.n
        if op == 5:
            return 512
        return 0


try:                                        # the store of this tree: slots, or one record (the old API)
    st = PO.FileStore("/f/posture")
    st.slots
    SLOTS = True
except AttributeError:
    st = PO.FileStore("/f/posture.bin", in_place=False)
    SLOTS = False


def save(k, buf):
    if SLOTS:
        st.save((k - 1) % 2, buf)
    else:
        st.save(buf)


def read(out):
    if SLOTS:
        return FL.read_newest(st, 3, out)[0]
    return PO.decode(st.load(), 3, out)


def cycle(dev, cut, k, buf):
    # one save of record k with the power lost after `cut` sector writes, then power back
    vfs.mount(vfs.VfsFat(dev), "/f")
    dev.ops = 0
    dev.cut = cut
    try:
        save(k, buf)
    except OSError:
        pass
    try:
        vfs.umount("/f")
    except OSError:
        pass
    dev.cut = -1
    return dev.ops


dev = Disk(256)
vfs.VfsFat.mkfs(dev)
buf = bytearray(PO.record_len(3))
out = array("i", [0, 0, 0])
for k in (1, 2):
    PO.encode(buf, [100 + k, 600, 900], 3, k)
    cycle(dev, -1, k, buf)
base = bytes(dev.mv)
runs = lost = 0
for k in range(3, 9):
    dev.mv[:] = base
    PO.encode(buf, [100 + k, 600, 900], 3, k)
    n1 = cycle(dev, -1, k, buf)
    PO.encode(buf, [101 + k, 600, 900], 3, k + 1)
    n2 = cycle(dev, -1, k + 1, buf)
    for c1 in range(n1 + 1):
        for c2 in range(n2 + 1):
            dev.mv[:] = base
            PO.encode(buf, [100 + k, 600, 900], 3, k)
            cycle(dev, c1, k, buf)              # a cut in record k ...
            PO.encode(buf, [101 + k, 600, 900], 3, k + 1)
            cycle(dev, c2, k + 1, buf)          # ... and another in record k + 1
            vfs.mount(vfs.VfsFat(dev), "/f")
            g = read(out)
            vfs.umount("/f")
            runs += 1
            if g < 0 or list(out)[1:] != [600, 900] or not 99 + k <= out[0] <= 101 + k:
                lost += 1
    base = bytes(dev.mv)
print("TWO_CUTS", runs, lost)
"""


@pytest.mark.mcu(targets=("unix-x64",))
def test_two_power_cuts_in_a_row_on_fat_keep_a_record():
    """FAT (MicroPython's VfsFat: rename does not replace), the power lost
    during one record and again during the next, at every sector write of
    each: a valid record (one of the last three) is always read back. The
    single-file temp + rename store lost it (a cut between its remove and
    rename leaves only the temporary file, which the next save truncates)."""
    out = run_micropython(FAT_TWO_CUTS)
    line = [x for x in out.splitlines() if x.startswith("TWO_CUTS")][0].split()
    runs, lost = int(line[1]), int(line[2])
    assert runs >= 50 and lost == 0, (runs, lost)
