"""The device application loop (device/app.py): behaviour on a fake HAL with a
scripted classifier, the hold state, MicroPython equality and heap_lock."""

import contextlib
import io
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

STANDINS = Path(__file__).resolve().parent / "standins"

from device import hand_config as hc  # noqa: E402
from device.app import App  # noqa: E402
from handfakes import FakeHAL, FakeModel, ScriptedClassifier  # noqa: E402
import mpy  # noqa: E402
from mpy import run_micropython  # noqa: E402

REST, OPEN, GRASP, CW, CCW = range(5)
V25 = 2500 * 65535 // 3300           # duty of 2.5 V on the 3.3 V supply


def make(script, conf=16000, contacts=(-1, -1, -1), cfg=None, posture="safe"):
    """App on a FakeHAL started at `posture` (default: SAFE_POSTURE_DD, as a
    board whose record holds it; None: a boot with no record)."""
    hal = FakeHAL()
    for r, c in enumerate(contacts):
        hal.contact_dd[r] = c
    clf = ScriptedClassifier(bytes(script), conf)
    app = App(hal, cfg=cfg, classifier=clf)
    if posture == "safe":
        posture = (cfg or hc).SAFE_POSTURE_DD
    app.start(posture)
    return app, hal


def trace(app, n):
    """Run n windows; per window (decision, angles, forces, duty, hold, pulses)."""
    out = []
    while app.windows < n:
        if app.step():
            out.append((app.decision, list(app.angles), list(app.forces), list(app.duty),
                        app.hold, list(app.pulses)))
    return out


def test_start_commands_the_given_posture_and_rest_keeps_it():
    app, hal = make([REST])
    want = [app.servos.pulse_of(i, hc.SAFE_POSTURE_DD[i]) for i in range(3)]
    assert list(hal.pulse) == want and list(app.angles) == list(hc.SAFE_POSTURE_DD)
    assert list(hal.duty) == [0, 0, 0] and hal.status_code == 1 and hal.emg_on
    app, hal = make([REST], posture=(300, 1200, 450))
    assert list(app.angles) == [300, 1200, 450] and app.servos.started
    trace(app, 20)                                   # rest: the hand stays there
    assert list(app.angles) == [300, 1200, 450]
    with pytest.raises(ValueError):                  # outside the travel: refused, not clamped
        make([REST], posture=(300, 1790, 450))


def test_grasp_closes_until_the_force_limit_and_no_further():
    # object touches fingers at 1000 and ring-little at 1100; nothing under the thumb
    app, hal = make([REST] * 5 + [GRASP] * 120, contacts=(-1, 1000, 1100))
    tr = trace(app, 125)
    stop = next(i for i, w in enumerate(tr) if max(w[2]) >= hc.GRIP_FORCE_LIMIT_MN)
    top = max(tr[stop][2])
    assert top >= hc.GRIP_FORCE_LIMIT_MN
    assert top < hc.GRIP_FORCE_LIMIT_MN + 1500      # overshoot bounded by the slow zone
    frozen = tr[stop][1]
    assert frozen[1] < hc.CLOSED_DD[1]               # stopped short of fully closed
    for w in tr[stop:]:
        assert w[1] == frozen                        # no further while grasp is held
    last = tr[-1]
    assert last[0] == GRASP
    assert last[3][1] > 0 and last[3][2] > 0         # touching regions vibrate
    assert last[3][0] == 0                           # the thumb touches nothing


def test_rest_mid_closing_stops_there():
    app, hal = make([REST] * 5 + [GRASP] * 10 + [REST] * 30)
    tr = trace(app, 45)
    release = (hc.VOTE_N + 1) // 2
    stopped = tr[15 + release - 1][1]
    assert hc.SAFE_POSTURE_DD[1] < stopped[1] < hc.CLOSED_DD[1]
    for w in tr[15 + release - 1:]:
        assert w[1] == stopped and w[0] == REST


def test_wrist_cw_then_ccw_stays_within_limits():
    app, hal = make([REST] + [CW] * 120 + [CCW] * 200)     # the user rests at the entry
    tr = trace(app, 321)
    wr = [w[1][2] for w in tr]
    assert max(wr) == hc.WRIST_CW_DD and min(wr) == hc.WRIST_CCW_DD
    assert all(hc.SERVO_MIN_DD[2] <= a <= hc.SERVO_MAX_DD[2] for a in wr)
    peak = wr.index(max(wr))
    assert wr[:peak + 1] == sorted(wr[:peak + 1])
    assert all(a == hc.SAFE_POSTURE_DD[0] for a in [w[1][0] for w in tr])   # thumb untouched


def test_vibration_within_2v5_and_zero_without_contact():
    app, hal = make([REST] * 3 + [GRASP] * 60 + [OPEN] * 60, contacts=(1200, 1000, -1))
    for dec, ang, forces, duty, hold, _ in trace(app, 123):
        for r in range(3):
            assert 0 <= duty[r] <= V25
            if forces[r] < hc.FORCE_RELEASE_MN:
                assert duty[r] == 0
    assert hal.duty_max > 0                          # it did vibrate at some point
    assert list(hal.duty) == [0, 0, 0]               # open again: no contact, no vibration


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 4), st.integers(0, 16384)), min_size=1, max_size=150),
       st.lists(st.integers(-1, 1800), min_size=3, max_size=3))
def test_pulses_never_leave_calibrated_range(script, contacts):
    hal = FakeHAL()
    for r in range(3):
        hal.contact_dd[r] = contacts[r]
    from array import array
    clf = ScriptedClassifier(bytes(c for c, _ in script), array("i", [q for _, q in script]))
    app = App(hal, classifier=clf)
    app.start(hc.SAFE_POSTURE_DD)
    trace(app, len(script) + 10)
    for i in range(3):
        lo = app.servos.pulse_of(i, hc.SERVO_MIN_DD[i])
        hi = app.servos.pulse_of(i, hc.SERVO_MAX_DD[i])
        assert lo <= hal.pulse_min[i] and hal.pulse_max[i] <= hi
        assert 500 <= hal.pulse_min[i] and hal.pulse_max[i] <= 2500
    assert not app.hold
    assert 0 <= hal.duty_max <= V25


def test_exception_enters_hold_and_explicit_rest_leaves_it():
    app, hal = make([REST] * 3 + [GRASP] * 40 + [REST] * 40, contacts=(-1, 1000, -1))
    trace(app, 20)                                   # closing and touching
    assert app.decision == GRASP and max(hal.duty) > 0
    hal.fail_fsr = 1                                 # the FSR bus fails
    trace(app, 21)
    assert app.hold and app.faults == 1 and isinstance(app.last_error, OSError)
    assert list(hal.duty) == [0, 0, 0] and hal.status_code == 2
    held = list(app.angles)
    hal.fail_fsr = -1                                # bus back, grasp still decided
    writes = hal.pulse_writes
    tr = trace(app, 43)
    assert all(w[4] for w in tr) and all(w[1] == held for w in tr)
    assert hal.pulse_writes == writes + 3 * len(tr)  # servos refreshed every window
    assert all(w[3] == [0, 0, 0] for w in tr)
    tr = trace(app, 43 + hc.HOLD_EXIT_REST_WINDOWS)  # explicit rest sequence
    assert tr[-2][4] and not tr[-1][4]
    assert hal.status_code == 1 and list(app.angles) == held


def test_classifier_exception_enters_hold():
    app, hal = make([GRASP] * 50)
    app.clf.raise_at = 10
    trace(app, 30)
    assert app.hold and isinstance(app.last_error, RuntimeError)
    assert app.decision == GRASP                      # decided, but no motion in hold
    a = list(app.angles)
    trace(app, 40)
    assert list(app.angles) == a


def test_fault_and_reset_keep_the_posture():
    """A reset is a power-on without the power cut: hold cleared, but the hand
    stays where it was commanded (it used to jump to SAFE_POSTURE_DD)."""
    app, hal = make([REST] * 10 + [CW] * 50)
    trace(app, 20)
    moved = list(app.angles)
    assert moved[2] > hc.SAFE_POSTURE_DD[2]           # the wrist turned
    app.fault()
    assert app.hold and hal.status_code == 2
    pulses = list(hal.pulse)
    app.reset()
    assert not app.hold and list(app.angles) == moved and list(hal.pulse) == pulses


def test_hal_mismatch_is_named():
    class M1k(FakeModel):
        fs = 1000
    with pytest.raises(ValueError, match="HAL fs is 2000 but the weights"):
        App(FakeHAL(), classifier=ScriptedClassifier(b"\x00", model=M1k()))
    class Odd(FakeModel):
        class_names = ("rest", "open", "pinch")
    with pytest.raises(ValueError, match="'pinch'"):
        App(FakeHAL(), classifier=ScriptedClassifier(b"\x00", model=Odd()))


def test_default_model_and_real_pipeline():
    hal = FakeHAL()
    app = App(hal)
    app.start()
    tr = trace(app, 30)
    assert len(tr) == 30 and app.windows == 30
    assert 0 <= app.confidence <= 16384 and 0 <= app.raw_class < 5
    assert not app.hold, app.last_error


# --- MicroPython --------------------------------------------------------------

SCENARIO = r"""
from handfakes import FakeHAL, ScriptedClassifier
from device.app import App
hal = FakeHAL()
hal.contact_dd[1] = 1000
hal.contact_dd[2] = 1100
clf = ScriptedClassifier(bytes([0] * 5 + [2] * 50 + [0] * 6 + [3] * 40 + [4] * 60 + [1] * 40))
app = App(hal, classifier=clf)
app.start()
out = []
while app.windows < 200:
    if app.step():
        out.append((app.decision, list(app.angles), list(app.forces), list(app.duty), app.hold))
print(out)
"""


@pytest.mark.mcu
def test_scenario_identical_under_micropython():
    got = run_micropython(SCENARIO, extra_path=[STANDINS]).strip()
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        exec(SCENARIO, {})
    assert got == buf.getvalue().strip()
    assert "True" not in got                          # never went into hold


HEAP = r"""
from handfakes import FakeHAL, ScriptedClassifier, run_locked
from device.app import App
hal = FakeHAL()
hal.contact_dd[1] = 1000
if USE_MODEL:
    app = App(hal)
else:
    app = App(hal, classifier=ScriptedClassifier(bytes([0] * 5 + [2] * 40 + [0] * 6 + [3] * 30 + [1] * 30)))
app.start()
if USE_MODEL:
    app.motion.run = 0          # the fake EMG never reads as the user's rest: armed as after one
run_locked(app, 2)
run_locked(app, 110)
print(app.windows, app.hold, app.faults, hal.duty_max, hal.pulse_writes)
"""


# unix ports and the boards with device/ precompiled (as shipped): compiling the
# whole App from .py leaves too little of a board's 143 KB heap to run it
@pytest.mark.mcu(targets=mpy.UNIX + mpy.MPY_BOARDS)
@pytest.mark.parametrize("use_model", [False, True])
def test_loop_allocates_nothing_under_heap_lock(use_model):
    out = run_micropython(HEAP.replace("USE_MODEL", str(use_model)), extra_path=[STANDINS]).split()
    assert out[0] == "110" and out[1] == "False" and out[2] == "0"
    assert int(out[4]) >= 3 * 100                    # no record: limp until the first movement
    if not use_model:
        assert int(out[3]) > 0                       # the grasp touched: vibration ran locked too


@pytest.mark.mcu
def test_hold_path_under_heap_lock_stays_in_hold():
    code = HEAP.replace("USE_MODEL", "False").replace("run_locked(app, 110)",
                                                       "hal.fail_fsr = 1\nrun_locked(app, 30)\nhal.fail_fsr = -1\nrun_locked(app, 40)")
    assert "fail_fsr" in code                        # the replace found HEAP's last run
    out = run_micropython(code, extra_path=[STANDINS]).split()
    # exceptions under heap_lock still enter hold (the MemoryError or OSError is caught)
    assert out[0] == "40" and out[1] == "True" and int(out[2]) >= 1


# --- in the simulator (hal_sim physics: servo, FSR-402 divider, coin motors) ---

def sim_app(script):
    world_mod = pytest.importorskip("hal_sim.world")
    hal_mod = pytest.importorskip("hal_sim.hal")
    world = world_mod.World(seed=3)
    hal = hal_mod.SimHAL(world)
    app = App(hal, classifier=ScriptedClassifier(bytes(script)))
    app.start()
    return app, world


def test_sim_grasp_stops_at_force_limit_with_vibration_on_touching_regions():
    app, world = sim_app([REST] * 10 + [GRASP] * 150)
    tr = trace(app, 160)
    stop = next(i for i, w in enumerate(tr) if max(w[2]) >= hc.GRIP_FORCE_LIMIT_MN)
    frozen = tr[stop][1]
    assert all(w[1] == frozen for w in tr[stop:])     # no further closing while grasp is held
    assert max(tr[-1][2]) < hc.GRIP_FORCE_LIMIT_MN + 1500
    true_n = list(world.forces)                      # the simulated physics, newtons
    assert max(true_n) * 1000 < hc.GRIP_FORCE_LIMIT_MN + 1500
    for r in range(3):
        touching = tr[-1][2][r] >= hc.FORCE_CONTACT_MN
        assert (tr[-1][3][r] > 0) == touching
        assert tr[-1][3][r] <= V25
    assert sum(tr[-1][2][r] >= hc.FORCE_CONTACT_MN for r in range(3)) >= 2
    # the device's force estimate (calibration table) agrees with the physics within 15 %
    for r in range(3):
        if true_n[r] > 0.5:
            assert abs(tr[-1][2][r] - 1000 * true_n[r]) <= 0.15 * 1000 * true_n[r] + 50


def test_sim_rest_mid_closing_stops_there_and_start_posture():
    app, world = sim_app([REST] * 5 + [GRASP] * 12 + [REST] * 40)
    assert len(world.angles) == 3
    tr = trace(app, 57)
    a = tr[20][1]
    assert all(w[1] == a for w in tr[20:]) and a[1] > hc.SAFE_POSTURE_DD[1]
    assert world.servo_limit_violations == 0


def test_an_entry_moves_nothing_until_the_users_rest():
    """After an entry (start, resume) a contraction already in progress moves
    nothing: the classifier moves the hand only after one window whose raw
    class is rest at the hold-exit confidence floor (device.hand.motion: `run` -1 until then).
    A low-confidence rest does not count. On the code before, the first
    grasp windows closed the hand at once."""
    script = [GRASP] * 20 + [REST] + [GRASP] * 20 + [REST] + [GRASP] * 30 + [OPEN] * 20 + [REST] + [OPEN] * 20
    app, hal = make(script)
    clf = app.clf
    clf.conf[20] = app.motion.conf - 1               # a rest below the floor: not the user's rest
    start = list(app.angles)
    tr = trace(app, 41)
    assert all(w[1] == start for w in tr) and app.motion.run < 0
    tr = trace(app, 72)                              # a confident rest, then the grasp closes
    assert app.motion.run >= 0 and tr[-1][1][1] > start[1] + 100
    app.still()
    app.resume()                                     # an entry again, the user opening
    here = list(app.angles)
    tr = trace(app, 92)
    assert all(w[1] == here for w in tr) and app.motion.run < 0
    tr = trace(app, 113)
    assert app.motion.run >= 0 and tr[-1][1][1] < here[1] - 100
