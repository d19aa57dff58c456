"""Issue 10 invariants: nothing moves unless the user means it. Posture
persistence, resets without jumps, watchdog/deadline, overruns, link commands
during a hold, a host that vanishes, boot failures, the signed ADC range on
the wire, small-int counters, and the faults benchmark's target."""

import json
import os
import subprocess
import sys
from array import array
from pathlib import Path

import pytest

STANDINS = Path(__file__).resolve().parent / "standins"

from device.link import frames as F  # noqa: E402
from device import hand_config as hc  # noqa: E402
from device.safety import posture as PO  # noqa: E402
from hal_sim import flash as FL  # noqa: E402
from host import protocol as P  # noqa: E402
from device.app import FAULT_FSR, FAULT_OVERRUN, FAULT_STALL, App  # noqa: E402
from device.ringbuf import RingBuffer, wrap_add, wrap_diff  # noqa: E402
from device.safety.watchdog import Guard  # noqa: E402
from handfakes import FakeHAL, ScriptedClassifier  # noqa: E402
from linkwire import Wire, decode_frames  # noqa: E402
from mpy import ROOT, run_micropython  # noqa: E402

REST, OPEN, GRASP, CW, CCW = range(5)


def fake_app(script, hal=None, cfg=None):
    hal = hal or FakeHAL()
    app = App(hal, cfg=cfg, classifier=ScriptedClassifier(bytes(script)))
    app.start()
    return app, hal


def windows(app, n):
    end = app.windows + n
    while app.windows < end:
        app.step()


# --- posture persistence -------------------------------------------------------

def test_posture_record_round_trip_and_corruption_is_refused():
    buf = bytearray(PO.record_len(3))
    PO.encode(buf, [1234, 50, 1800], 3, 7)
    out = array("i", [0, 0, 0])
    assert PO.decode(bytes(buf), 3, out) == 7 and list(out) == [1234, 50, 1800]
    for i in range(len(buf)):
        bad = bytearray(buf)
        bad[i] ^= 0x10
        assert PO.decode(bytes(bad), 3, out) == -1, i
    assert PO.decode(bytes(buf[:-1]), 3, out) == -1 and PO.decode(None, 3, out) == -1


def test_file_store_a_torn_slot_file_is_harmless(tmp_path):
    base = str(tmp_path / "posture")
    st = PO.FileStore(base)
    buf = bytearray(PO.record_len(3))
    PO.encode(buf, [600, 700, 800], 3, 1)
    st.save(0, buf)
    with open(base + ".1", "wb") as f:                 # a power cut during the next write
        f.write(b"MH\x02")
    out = array("i", [0, 0, 0])
    assert FL.read_newest(st, 3, out) == (1, 0) and list(out) == [600, 700, 800]


def store_hal():
    """A FakeHAL with a flash posture store and a reset-surviving RAM."""
    return FakeHAL(posture_store=FL.MemStore(), posture_fast=FL.SimRtc())


def test_first_movement_saves_the_live_posture_and_a_reboot_restores_the_last_one():
    hal = store_hal()
    app, _ = fake_app([REST] * 5 + [CW] * 30 + [REST] * 200, hal)
    assert not app.servos.started and hal.posture_store.writes == 0      # no record: limp, nothing saved
    windows(app, 7)                                    # the first CW decision: live, recorded
    live = list(hc.SAFE_POSTURE_DD)
    assert app.servos.started and app.angles[:2] == array("i", live[:2]) and hal.posture_store.writes == 1
    assert 0 < app.angles[2] - live[2] <= app.servos.step_max[2]     # and its first step
    windows(app, 150)                                  # turned, then rested: settled, saved
    moved = list(app.angles)
    assert moved[2] > live[2]
    # one write for the settled posture, one mid-movement record beyond the first slew step
    # and one per 30 degrees of the turn from it
    turned = moved[2] - live[2]
    assert hal.posture_store.writes == 3 + turned // (hc.POSTURE_MOVING_SAVE_DD + 1)
    out = array("i", [0, 0, 0])
    assert FL.read_newest(hal.posture_store, 3, out)[0] >= 0 and list(out) == moved
    pulses = list(hal.pulse)
    app2, _ = fake_app([REST], hal)                    # reset: a new App on the same board
    assert list(app2.angles) == moved and list(hal.pulse) == pulses
    assert app2.posture.source == "fast"
    hal.posture_fast.power_off()                       # power cycle: the flash record
    app3, _ = fake_app([REST], hal)
    assert list(app3.angles) == moved and app3.posture.source == "store"


def test_posture_writes_are_rate_limited_and_only_after_settling():
    hal = store_hal()
    # wrist back and forth, each movement 8 windows, no pause: never settled
    script = [REST] * 3 + [OPEN] * 3 + ([CW] * 8 + [CCW] * 8) * 20 + [REST] * 100
    app, _ = fake_app(script, hal)
    windows(app, 6 + 16 * 20)
    assert hal.posture_store.writes == 2               # the record made going live, one mid-movement marker
    assert hal.posture_fast.writes > 100               # the reset-surviving RAM follows every change
    windows(app, 100)
    assert hal.posture_store.writes == 3               # settled: the record is no longer a mid-movement one


def test_a_failing_store_never_stops_the_hand():
    hal = store_hal()
    hal.posture_store.fail = True
    app, _ = fake_app([REST] * 3 + [CW] * 20 + [REST] * 100, hal)
    windows(app, 120)
    assert not app.hold and app.posture.errors >= 1 and app.angles[2] > hc.SAFE_POSTURE_DD[2]


def test_a_restored_posture_outside_the_travel_is_rejected_and_the_hand_stays_limp():
    hal = store_hal()
    buf = bytearray(PO.record_len(3))
    PO.encode(buf, [0, 1790, 900], 3, 3)
    hal.posture_store.save(0, buf)
    k = PO.PostureKeeper(3, hc, 32000, hal.posture_store, hal.posture_fast)
    assert k.restore() is None and k.status == PO.R_INVALID
    app, _ = fake_app([REST], hal)
    assert app.posture.status == PO.R_INVALID
    windows(app, 10)
    assert not app.servos.started and list(hal.pulse) == [0, 0, 0]      # nothing commanded, no clamp


# --- overruns, deadline, counters ---------------------------------------------

def test_reader_takes_the_newest_complete_window_and_counts_the_skipped():
    r = RingBuffer(1, 8, 4, 0, 4095, capacity=16)
    f = array("H", [0])
    for i in range(40):
        f[0] = i
        r.push_frame(f)
    s = r.next_window()
    newest = [r.buf[s + k] for k in range(8)]
    assert newest == list(range(32, 40))               # not the oldest surviving one
    assert r.intact() and r.take_lost() == 8 and r.take_lost() == 0 and r.overruns == 8


def test_a_window_overwritten_while_it_is_read_is_torn():
    r = RingBuffer(1, 8, 4, 0, 4095, capacity=12)
    f = array("H", [1])
    for _ in range(8):
        r.push_frame(f)
    assert r.next_window() >= 0
    for _ in range(4):                                  # the writer reaches the window's first slot
        r.push_frame(f)
    assert r.intact()
    r.push_frame(f)
    assert not r.intact() and r.overruns == 1


def test_counters_wrap_below_2_30_without_forming_it():
    m = (1 << 30) - 1
    assert wrap_add(m, 1) == 0 and wrap_add(m - 5, 10) == 4 and wrap_add(3, 4) == 7
    assert wrap_diff(2, m) == 3 and wrap_diff(m, 2) == -3
    r = RingBuffer(3, 128, 64)
    r.start_at(m - 10)
    f = array("H", [5, 5, 5])
    for _ in range(200):
        r.push_frame(f)
    assert r.written == 189 and r.next_window() >= 0


def test_sustained_loss_holds_the_hand_and_single_losses_do_not():
    app, hal = fake_app([REST] * 5 + [GRASP] * 400)
    windows(app, 20)
    for _ in range(6):                                  # one window lost every 5th window
        app.clf.ring.lost += 1
        windows(app, 5)
    assert not app.hold and app.lost_windows == 6
    app.clf.ring.lost += 4                              # 4 lost at once: score 16
    windows(app, 1)
    assert app.hold and app.hold_reason == FAULT_OVERRUN and list(hal.duty) == [0, 0, 0]


def test_software_deadline_turns_the_motors_off_and_the_app_holds():
    app, hal = fake_app([REST] * 3 + [GRASP] * 200)
    hal.contact_dd[1] = 700
    windows(app, 60)
    assert max(hal.duty) > 0
    held = list(hal.pulse)
    limit = hc.DEADLINE_HOPS * 64
    app.guard.tick(limit - 1)
    assert max(hal.duty) > 0
    app.guard.tick(1)                                   # the loop stalled DEADLINE_HOPS hops
    assert list(hal.duty) == [0, 0, 0] and list(hal.pulse) == held
    windows(app, 1)
    assert app.hold and app.hold_reason == FAULT_STALL and app.guard.trips == 1


def test_watchdog_is_fed_only_by_processed_windows():
    class WDT:
        feeds = 0

        def feed(self):
            self.feeds += 1
    app, hal = fake_app([REST] * 20)
    app.guard.wdt = w = WDT()
    windows(app, 10)
    assert w.feeds == 10
    app.clf.raise_at = app.clf.i                        # the classifier fails: no feed
    windows(app, 1)
    assert w.feeds == 10 and app.hold


def test_guard_rejects_limits_that_could_leave_small_ints():
    with pytest.raises(ValueError):
        Guard(FakeHAL(), 1 << 29)


def test_a_disconnected_fsr_holds_and_blocks_closing():
    cfg = hc.Config(FSR_OPEN_MAX_COUNTS=20)
    hal = FakeHAL()
    for r in range(3):
        hal.fsr[r] = 45                                  # 1 MOhm across each FSR: baseline
    app, _ = fake_app([REST] * 5 + [GRASP] * 100, hal, cfg)
    windows(app, 10)
    assert not app.hold and app.tactile.open_region < 0
    hal.fsr[1] = 0                                       # the fingers' FSR cable is cut
    windows(app, hc.FSR_OPEN_WINDOWS)
    assert app.hold and app.hold_reason == FAULT_FSR
    a = list(app.angles)
    windows(app, 40)
    assert list(app.angles) == a                         # grasp decided, nothing closes


# --- the link: commands never clear a hold or move the hand --------------------

def sim_board(link=None):
    from hal_sim.faults import SimBoard, SimLink
    from hal_sim.session import load_weights
    from hal_sim.world import World
    world = World(seed=4)
    world.set_gesture("rest")
    sb = SimBoard(world, load_weights())
    sb.link = link or SimLink(world, 64)
    sb.boot()
    return sb


def test_set_mode_run_in_hold_keeps_the_hold_and_the_posture():
    sb = sim_board()
    sb.run_windows(10)
    sb.app.fault(2)
    a = list(sb.app.angles)
    sb.link.send(F.C_SET_MODE, bytes([F.MODE_RUN]))
    sb.run_windows(5)
    assert sb.app.hold and list(sb.app.angles) == a and sb.board.mode == F.MODE_RUN


def test_streaming_host_that_vanishes_returns_to_run_on_hold():
    sb = sim_board()
    sb.run_windows(5)
    sb.link.send(F.C_START_STREAM, bytes([32, 1, 0]))
    t0 = sb.world.t
    while sb.board.mode != F.MODE_STREAM:
        sb.step()
    for _ in range(4):                                   # keepalives keep it streaming
        end = sb.world.t + sb.world.fs // 2
        sb.run_until(end)
        sb.link.send(F.C_KEEPALIVE)
    assert sb.board.mode == F.MODE_STREAM and sb.board.link_faults == 0
    while sb.board.mode == F.MODE_STREAM:                # now silence
        sb.step()
    silent = (sb.world.t - t0) / sb.world.fs - 2.0
    assert 1.9 <= silent <= 2.2, silent
    assert sb.board.mode == F.MODE_RUN and sb.app.hold and sb.board.link_faults == 1


def test_a_host_that_leaves_the_board_idle_gives_the_hand_back():
    sb = sim_board()
    sb.run_windows(5)
    sb.link.send(F.C_SET_MODE, bytes([F.MODE_IDLE]))
    while sb.board.mode != F.MODE_IDLE:
        sb.step()
    t0 = sb.world.t
    a = list(sb.app.angles)
    while sb.board.mode == F.MODE_IDLE:
        sb.step()
    assert 1.9 <= (sb.world.t - t0) / sb.world.fs <= 2.2
    assert sb.board.mode == F.MODE_RUN and sb.app.hold and list(sb.app.angles) == a


def test_hil_starts_from_the_board_posture_and_keeps_its_hold():
    from hal_sim.faults import HilHost
    from hal_sim.world import World
    sb = sim_board()
    sb.run_windows(5)
    sb.app.fault(2)
    a = list(sb.app.angles)
    host = World(seed=8)
    host.set_gesture("grasp")                            # the host's subject grasps
    sb.link.host = HilHost(host, sb.world, 64, 30)
    sb.link.send(F.C_SET_MODE, bytes([F.MODE_HIL]))
    sb.step()                                            # the whole HIL run, then the host vanishes
    assert sb.board.mode == F.MODE_RUN and sb.app.hold and list(sb.app.angles) == a


def test_boot_failure_is_visible_and_keeps_the_grip(tmp_path, capsys):
    from device import board_main
    sb = sim_board()
    sb.world.set_gesture("open")                       # the user's first movement: live, recorded
    sb.run_windows(40)
    assert sb.app.servos.started
    sb.world.set_gesture("rest")
    sb.run_windows(40)
    a = list(sb.app.angles)
    pulses = [s.pulse_us for s in sb.world.hand.servos]
    (tmp_path / "weights_bad.py").write_text("CHANNELS = (\n")
    sys.path.insert(0, str(tmp_path))
    try:
        sb.reset(0.5, weights="weights_bad")
    finally:
        sys.path.remove(str(tmp_path))
    err = capsys.readouterr().err.strip().splitlines()
    assert err and err[-1].startswith("myohand: cannot start: weights_bad.py: SyntaxError")
    b = sb.board
    assert sb.app is None and b.flags & F.IF_BOOT_ERROR
    assert list(b.restored) == a and all(m.duty == 0 for m in sb.world.motors)
    assert [s.pulse_us for s in sb.world.hand.servos] == pulses    # commanded again, no jump
    sb.link.send(F.C_GET_INFO)
    sb.link.send(F.C_SET_MODE, bytes([F.MODE_RUN]))
    for _ in range(20):
        b.step()
        board_main.blink(b)
    got = decode_frames(sb.link.outbox)
    info = [P.parse_info(p, 0, len(p)) for t, p in got if t == F.T_INFO][0]
    assert info["error"].startswith("myohand: cannot start: weights_bad.py")
    naks = [P.parse_reply(t, p) for t, p in got if t == F.T_NAK]
    assert naks and naks[0][0] == F.C_SET_MODE and naks[0][2] == F.ERR_BOOT
    assert sb.hal.status_code in (0, board_main.STATUS_BOOT_ERROR)


def test_bad_weights_name_the_file_and_the_problem():
    from device import board_main
    with pytest.raises(ValueError, match=r"^device/weights_nope.py: \w*Error: "):
        board_main.load_weights("device.weights_nope")


# --- protocol v2 ---------------------------------------------------------------

def test_signed_adc_range_survives_info_and_samples():
    b = P.info_payload(3, 1000, -32768, 32767, 3, 3, 1, 0, 128, 64, "fw", ("rest", "open"))
    d = P.parse_info(b, 0, len(b))
    assert (d["adc_min"], d["adc_max"], d["error"]) == (-32768, 32767, "")
    buf = bytearray(64)
    n = P.put_samples_header(buf, 0, 5, 3, 2, P.ENC_S16)
    vals = [-32768, -1, 0, 1, 32767, -200]
    for j, v in enumerate(vals):
        P.put_value(buf, P.SAMPLE_HEADER, j, v, P.ENC_S16)
    assert P.check_samples(buf, 0, n, 3) == 2
    assert [P.get_value(buf, P.SAMPLE_HEADER, j, P.ENC_S16) for j in range(6)] == vals


@pytest.mark.mcu
def test_info_and_signed_samples_identical_under_micropython():
    code = r"""
from host import protocol as P
b = P.info_payload(3, 1000, -32768, 32767, 3, 3, 1, 0, 128, 64, "fw", ("rest",), "boot error")
print(bytes(b).hex(), P.parse_info(b, 0, len(b))["adc_min"])
"""
    got = run_micropython(code).split()
    b = P.info_payload(3, 1000, -32768, 32767, 3, 3, 1, 0, 128, 64, "fw", ("rest",), "boot error")
    assert got == [b.hex(), "-32768"]


def test_stream_mode_sends_signed_counts_for_a_signed_adc():
    from device.link.stream_mode import StreamMode
    sm = StreamMode(FakeHAL(adc_min=-32768, adc_max=32767), Wire(), F.Encoder())
    assert sm.kind == F.ENC_S16


# --- the simulator's slew checker is not vacuous ---------------------------------

def test_slew_checker_flags_a_jump_and_exempts_only_the_first_pulse():
    from hal_sim import invariants
    chk = invariants.SlewChecker()
    chk.write(1, 1200)                                  # first boot
    chk.write(1, 1220)                                  # 2 degrees: fine
    chk.write(1, 0)                                     # a reset: no pulses
    chk.write(1, 1600)                                  # ... then a jump of 40 degrees
    assert chk.violations and chk.violations[0][0] == 1
    chk.violations.clear()                              # (this test's jump was on purpose)


# --- CircuitPython clock, UART timeout ---------------------------------------------

def test_ticks_diff_wraps_at_2_30():
    from device.ticks import ticks_diff as td
    assert td(5, (1 << 30) - 5) == 10 and td((1 << 30) - 5, 5) == -10 and td(100, 40) == 60
    assert td(5 + (1 << 62), (1 << 62) - 5) == 10          # the 64-bit unix port's period


@pytest.mark.mcu
def test_uart_link_read_times_out():
    out = run_micropython(r"""
from device.link.links import UartLink
class U:
    def any(self):
        return 0
l = UartLink(U(), timeout_ms=50)
print("GOT", l.readinto(bytearray(4), 4))
""")
    assert "GOT 0" in out


# --- the benchmark ------------------------------------------------------------------

def _faults(*args):
    """Rows of `benchmarks/faults.py --json ARGS`; its exit status says whether
    every row met the target (1: some row missed it)."""
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "faults.py"), "--json", *args], cwd=ROOT,
                       capture_output=True, text=True, timeout=1800,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert p.returncode in (0, 1), p.stderr
    rows = json.loads(p.stdout.strip().splitlines()[-1])["scenarios"]
    missed = [r for r in rows if not (r["unintended_travel_deg"] == 0.0 and not r["object_dropped"]
                                      and r["slew_violations"] == 0)]
    assert (p.returncode == 1) == bool(missed), (p.returncode, missed)
    return rows, missed


FAULT_KEYS = {"name", "unintended_travel_deg", "max_step_deg", "object_dropped", "grasp_missed", "windows_to_safe",
              "motors_off_when_safe", "known_limit", "slew_violations", "record_lag_deg",
              "subject", "moving_at_fault", "fault_s", "travel_before_fault_deg"}


# rows of benchmarks/faults.py on the default subject that miss the target today
# (docs/safety.md, "What is left"); every other row must meet it
FAULT_ROWS_OPEN = {
    "power_cycle_mid_grasp_gap_2s",      # unpowered 2 s: the object back-drives the limp fingers, grip lost
}


def test_faults_benchmark_meets_its_target_on_every_row_of_the_default_user():
    """Every scenario on the shipped default subject (the benchmark's other four
    users are its long run): fault times from the twin's motion, the closing
    faults land while the hand moves, and every row meets the target
    except the rows of FAULT_ROWS_OPEN (docs/safety.md, "What is left"): one of
    them missing is an xfail that names it, any other row missing fails."""
    rows, missed = _faults("--subject", "18")
    assert len(rows) >= 23
    for r in rows:
        assert set(r) == FAULT_KEYS and r["subject"] == "18", r
        if not r["name"].endswith("_during_grasp") and r["name"] != "ring_counter_near_wrap":
            assert r["travel_before_fault_deg"] > 10.0, r   # a hold-time fault: the hand had closed
    moving = {r["name"] for r in rows if r["moving_at_fault"]}
    assert {"reset_while_closing_gap_0.5s", "set_mode_run_during_grasp"} <= moving, moving
    other = [r for r in missed if r["name"] not in FAULT_ROWS_OPEN]
    assert not other, other
    if missed:
        pytest.xfail("open rows (docs/safety.md, What is left): %s"
                     % ", ".join("%s (travel %.2f, step %.2f, dropped %s)" % (
                         r["name"], r["unintended_travel_deg"], r["max_step_deg"], r["object_dropped"])
                         for r in missed))
    assert not missed, missed


def test_power_cut_after_the_last_move_of_a_moving_user_is_within_the_slew_step():
    """On the shipped default subject, who grasps with the shipped weights: a
    power cut 0.3 / 0.8 s after the hand's last move comes after a real
    movement (the twin had moved more than 10 degrees, its last move after
    the grasp began, the hand still at the cut) and restores a posture within
    one slew step."""
    names = ("power_cut_0.3s_after_last_move", "power_cut_0.8s_after_last_move")
    args = ["--subject", "18"]
    for n in names:
        args += ["--only", n]
    rows, _ = _faults(*args)
    assert [r["name"] for r in rows] == list(names)
    grasp_s = 1.0                               # benchmarks/faults.py STEPS: rest 1 s, then grasp
    for r in rows:
        assert r["travel_before_fault_deg"] > 10.0, r           # the hand moved before the cut
        after = float(r["name"].split("_")[2][:-1])
        assert not r["moving_at_fault"] and r["fault_s"] - after >= grasp_s, r
        assert r["slew_violations"] == 0 and r["max_step_deg"] <= 9.6 and not r["object_dropped"], r
        assert r["record_lag_deg"] <= 6.4, r


@pytest.mark.mcu
def test_stream_with_classification_allocates_nothing_per_frame():
    """stream_mode used to bind `push_frame` per frame (an allocation)."""
    out = run_micropython(r"""
import micropython
from array import array
from handfakes import FakeHAL, ScriptedClassifier
from device.app import App
from device.link import frames as F
from device.link.stream_mode import StreamMode
from linkwire import Wire
import gc
gc.collect()                # the imports' compile garbage, before the App's 3 KB ring
hal = FakeHAL()
app = App(hal, classifier=ScriptedClassifier(bytes([0] * 50)))
app.start()
sm = StreamMode(hal, Wire(keep=False), F.Encoder(), app)
sm.start(32, 1, F.SF_CLASSIFY)
f = array("H", [2048, 2000, 2100])
def frames(k):
    sent = 0
    for i in range(k):
        for s in range(32):
            f[0] = (i * 32 + s) & 4095
            sm.ring.push_frame(f)
        sent += sm.poll()
    return sent
frames(2)
micropython.heap_lock()
try:
    n = frames(20)
finally:
    micropython.heap_unlock()
print("SENT", n, app.clf.i > 5)
""", extra_path=[STANDINS])
    assert "SENT 20 True" in out


@pytest.mark.mcu
def test_board_counters_and_clocks_stay_small_across_their_wraps():
    out = run_micropython(r"""
import machine
machine.configure("esp32")
from boards.esp32.hal import Esp32HAL
from device.ringbuf import RingBuffer
hal = Esp32HAL()
ring = RingBuffer(3, 128, 64)
hal.start_emg(ring)
hal.frames = (1 << 30) - 2
machine.idle()
machine.idle()
print("ESP32", hal.frames)
import supervisor
T = [(1 << 29) - 3]
supervisor.ticks_ms = lambda: T[0]
from boards.circuitpython.hal import CircuitPythonHAL
from device.ticks import ticks_diff
cp = CircuitPythonHAL()
a = cp.ticks_us()
T[0] = 4                    # ticks_ms wrapped at 2**29: 7 ms later
b = cp.ticks_us()
cp._us = (1 << 30) - 1000   # and the microsecond clock near its own wrap
c = cp.ticks_us()
T[0] = 6
d = cp.ticks_us()
print("CP", ticks_diff(b, a), ticks_diff(d, c), d < (1 << 30))
""", extra_path=[STANDINS])
    assert "ESP32 0" in out and "CP 7000 2000 True" in out


def test_trainer_link_reports_a_board_that_did_not_start():
    from trainer.link import Link, LinkError
    from hal_sim.faults import SimBoard, SimLink
    from hal_sim.session import load_weights
    from hal_sim.world import World
    world = World(seed=2)
    sb = SimBoard(world, load_weights())
    sb.link = SimLink(world, 64)
    sb.boot(weights="device.weights_that_do_not_exist")

    class Ser:
        """pyserial-shaped: writes go to the board, reads run the board loop."""
        in_waiting = 0

        def write(self, data):
            sb.link.inbox += data

        def flush(self):
            pass

        def read(self, n):
            for _ in range(5):
                sb.board.step()
            d = bytes(sb.link.outbox[:n])
            del sb.link.outbox[:n]
            return d

        def close(self):
            pass
    link = Link("sim", ser=Ser())
    with pytest.raises(LinkError, match="did not start: myohand: cannot start: "
                                        "device/weights_that_do_not_exist.py: \\w+Error"):
        link.hello()


def test_micropython_names_the_weights_file_of_a_syntax_error(tmp_path):
    (tmp_path / "weights_cut.py").write_text("FORMAT = 'myohand-weights'\nW1 = (1, 2,\n")
    out = run_micropython(r"""
from device import board_main
try:
    board_main.load_weights("weights_cut")
except ValueError as e:
    print("ERR", e)
""", extra_path=[tmp_path])
    assert out.startswith("ERR weights_cut.py: SyntaxError")


def test_pico_board_starts_and_feeds_its_watchdog_unless_nowdt_exists(tmp_path):
    code = r"""
import machine, os
machine.configure("rp2")
from boards.pico.hal import PicoHAL
from device import board_main
from linkwire import Wire
L = lambda: Wire(keep=False)        # a silent host
b = board_main.build(PicoHAL(), L)
b.app.motion.run = 0        # the fake ADC never reads as the user's rest: armed as after one
b.run(20)
w = machine.wdts
print("WDT", len(w), w[0].timeout if w else 0, w[0].feeds if w else 0, b.app.windows)
open(board_main.NO_WATCHDOG_FILE, "w").close()
machine.configure("rp2")
del machine.wdts[:]
b = board_main.build(PicoHAL(), L)
b.run(5)
print("NOWDT", len(machine.wdts), b.app.guard.wdt is None)
"""
    import subprocess as sp
    from mpy import micropython_exe, mpy_env
    p = sp.run([micropython_exe(), "-c", code], capture_output=True, text=True, cwd=tmp_path,
               env=mpy_env([STANDINS]), timeout=120)
    assert p.returncode == 0, p.stderr
    assert "WDT 1 %d 20 20" % hc.WDT_TIMEOUT_MS in p.stdout and "NOWDT 0 True" in p.stdout
    assert (tmp_path / "posture.0").exists()             # the first-boot record, in slot 0


@pytest.mark.mcu
def test_pico_scratch_ram_keeps_the_posture_allocation_free():
    out = run_micropython(r"""
import machine, micropython
machine.configure("rp2")
from array import array
from boards.pico.hal import ScratchRam
from device.safety import posture as PO
from device import hand_config as hc
class Mem:       # machine.mem32 stand-in; addresses are long ints on 32-bit ports:
    def __init__(self):     # looked up, not computed with (that would allocate)
        self.w = array("i", [0] * 4)
        self.slot = {0x4005800C + 4 * i: i for i in range(4)}
    def __setitem__(self, a, v):
        self.w[self.slot[a]] = v
    def __getitem__(self, a):
        return self.w[self.slot[a]]
ram = ScratchRam(Mem())
print("EMPTY", ram.load(0), ram.load(1))
buf = bytearray(PO.record_len(3))
PO.encode(buf, [1500, 1650, 900], 3, 200)
micropython.heap_lock()
try:
    ram.save(1, buf)
finally:
    micropython.heap_unlock()
PO.encode(buf, [1510, 1650, 900], 3, 201)
ram.save(0, buf)
out = array("i", [0, 0, 0])
k = PO.PostureKeeper(3, hc, 32000, ram, None)
print("BACK", PO.decode(ram.load(1), 3, out), list(out), k.load(1, out), k.gen[1], k.slot[1], list(out))
ram.mem.w[0] ^= 1 << 3                  # slot 0 torn: the other slot's record
print("CORRUPT", PO.decode(ram.load(0), 3, out), ram.load(0) is None, k.load(1, out), k.gen[1], k.slot[1], list(out))
""", extra_path=[STANDINS])
    assert "EMPTY None None" in out and "BACK 200 [1500, 1650, 900] 2 201 0 [1510, 1650, 900]" in out
    assert "CORRUPT -1 False 2 200 1 [1500, 1650, 900]" in out


def test_every_test_docs_safety_names_exists():
    """docs/safety.md names only tests that exist: `tests/f.py::name` in that
    file, a bare `test_name` in some tests/*.py."""
    import glob
    import re
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    doc = open(os.path.join(root, "docs", "safety.md")).read()
    srcs = {os.path.basename(p): open(p).read() for p in glob.glob(os.path.join(root, "tests", "*.py"))}
    every = "\n".join(srcs.values())
    named = re.findall(r"tests/(\w+\.py)::(test_\w+)", doc)
    assert len(named) >= 10
    for f, name in named:
        assert f in srcs and re.search(r"def %s\(" % name, srcs[f]), (f, name)
    for name in set(re.findall(r"`(test_\w+)", doc)):
        assert re.search(r"def %s\(" % name, every), name
