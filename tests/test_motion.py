"""The motion authority (device/hand/motion.py): the only writer of servo pulses and
motor duty; the grip-force limit at every entry, start included; the hold-exit
rule on the raw class; HIL never drives the board's servos unless configured;
a boot with no valid posture record commands no opening. Each hazard test
here failed on the code before device/hand/motion.py (docs/safety.md, "Motion authority")."""

import ast
from array import array
from pathlib import Path

import pytest

from device.link import frames as F
from device import hand_config as hc
from device.safety import posture as PO
from hal_sim import flash as FL
from device.app import FAULT_SIGNAL, App
from handfakes import FakeHAL, ScriptedClassifier
import mpy
from mpy import ROOT, run_micropython

STANDINS = Path(__file__).resolve().parent / "standins"
REST, OPEN, GRASP, CW, CCW = range(5)
WRITES = ("servo_pulse_us", "motor_duty")


def windows(app, n):
    end = app.windows + n
    while app.windows < end:
        app.step()


# --- one writer -----------------------------------------------------------------

def _calls(path):
    """(function name, called attribute, args) of every call of a HAL write in `path`."""
    tree = ast.parse(path.read_text(), str(path))
    out = []

    def visit(node, fn):
        for child in ast.iter_child_nodes(node):
            name = child.name if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)) else fn
            if isinstance(child, ast.Call) and isinstance(child.func, ast.Attribute) \
                    and child.func.attr in WRITES + ("window",):
                out.append((name, child.func.attr, child.args))
            visit(child, name)
    visit(tree, None)
    return out


def test_only_the_motion_authority_writes_servo_pulses_and_motor_duty():
    """Scans device/ and boards/: a HAL servo or motor write outside
    device/hand/motion.py is allowed only as a HAL's own method forwarding the same
    call (device/link/hal_stream.py), and the software deadline's IRQ motors-off
    (device/safety/watchdog.py, duty 0: it can only stop). `Motion.window`, the one
    call that moves the hand toward a gesture, is called only by the App."""
    bad = []
    for top in ("device", "boards"):
        for path in sorted((ROOT / top).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            for fn, attr, args in _calls(path):
                if attr == "window":
                    if rel != "device/app.py" and rel != "device/hand/motion.py":
                        bad.append((rel, fn, attr))
                    continue
                if rel == "device/hand/motion.py" or fn == attr:
                    continue
                if rel == "device/safety/watchdog.py" and attr == "motor_duty" and len(args) == 2 \
                        and isinstance(args[1], ast.Constant) and args[1].value == 0:
                    continue
                bad.append((rel, fn, attr))
    assert bad == []


# --- grip force at every entry, start included ------------------------------------

def _squeezing_start(cfg=None):
    from hal_sim.hal import SimHAL
    from hal_sim.world import World
    world = World(seed=3)
    world.set_gesture("rest")
    hal = SimHAL(world)
    buf = bytearray(PO.record_len(3))
    for slot in (0, 1):                  # a settled record in both slots (a trusted store)
        PO.encode(buf, [hc.CLOSED_DD[0], hc.CLOSED_DD[1], 900], 3, 1 + slot)    # fully closed on the object
        hal.posture_store.save(slot, buf)
    app = App(hal, cfg=cfg, classifier=ScriptedClassifier(bytes([REST])))
    app.start()
    return app, world


def test_a_start_record_that_squeezes_is_brought_within_the_grip_limit():
    """Finding: a start record with the fingers closed past the object
    squeezed it at 8.8 N against the 5 N limit (the start posture was
    commanded without the limit). Now the entry's relief backs the fingers
    off at the slow step until every region is within the limit; the object
    stays gripped and no commanded step exceeds the slew step."""
    app, world = _squeezing_start()
    assert list(app.angles) == [hc.CLOSED_DD[0], hc.CLOSED_DD[1], 900]
    prev = list(app.angles)
    top = 0.0
    for _ in range(150):
        windows(app, 1)
        top = max(top, max(world.forces))
        for i in range(3):
            assert abs(app.angles[i] - prev[i]) <= app.servos.step_max[i]
        prev = list(app.angles)
    assert top > 8.0                                 # it did squeeze at the start
    assert max(world.forces) * 1000 <= hc.GRIP_FORCE_LIMIT_MN
    assert max(app.forces) <= hc.GRIP_FORCE_LIMIT_MN
    assert world.hand.holding                        # still gripped
    for i in range(2):
        assert 0 < hc.CLOSED_DD[i] - app.angles[i] <= hc.GRIP_RELIEF_MAX_DD
    assert not app.motion.relief[2] and app.angles[2] == 900


def test_relief_waits_for_the_hold_and_is_bounded():
    """On hold nothing moves (the relief waits); an FSR stuck high backs its
    servo off by at most GRIP_RELIEF_MAX_DD; the user's first movement ends
    the relief."""
    hal = FakeHAL()
    hal.fsr[1] = 4000                                # stuck high: 30 N whatever the angle
    app = App(hal, classifier=ScriptedClassifier(bytes([REST]), conf=100))     # rest, not confident
    app.start((600, 1500, 900), hold_reason=2)
    windows(app, 30)
    assert app.hold and list(app.angles) == [600, 1500, 900]
    app.reset()                                      # code on the board clears the hold
    windows(app, 300)
    assert app.angles[1] == 1500 - hc.GRIP_RELIEF_MAX_DD and not app.motion.relief[2]
    assert app.angles[0] == 600
    app2 = App(FakeHAL(), classifier=ScriptedClassifier(bytes([REST] * 3 + [OPEN] * 100)))
    app2.motion.hal.fsr[1] = 4000
    app2.start((600, 1500, 900))
    windows(app2, 5)                                 # the user opens: the relief is over
    assert not app2.motion.relief[2]


# --- the hold-exit rule: the user's muscles, the raw class ------------------------

def test_low_confidence_grasp_never_leaves_a_signal_hold():
    """Finding: 16 windows of GRASP at confidence 0.37 (which the gate turns
    into rest) released a signal hold, and the hand then closed. Now only
    raw rest at or above CONF_MIN_Q14 counts."""
    low = int(0.37 * 16384)
    hal = FakeHAL()
    app = App(hal, classifier=ScriptedClassifier(bytes([GRASP] * 400), conf=low))
    app.start(hc.SAFE_POSTURE_DD)
    app.fault(FAULT_SIGNAL)
    windows(app, 5 * hc.HOLD_EXIT_REST_WINDOWS)
    assert app.hold and list(app.angles) == list(hc.SAFE_POSTURE_DD)
    # confident raw rest leaves it after exactly HOLD_EXIT_REST_WINDOWS windows
    app2 = App(FakeHAL(), classifier=ScriptedClassifier(bytes([REST] * 400), conf=hc.CONF_MIN_Q14))
    app2.start(hc.SAFE_POSTURE_DD)
    app2.fault(FAULT_SIGNAL)
    windows(app2, hc.HOLD_EXIT_REST_WINDOWS - 1)
    assert app2.hold
    windows(app2, 1)
    assert not app2.hold
    # rest just below the floor, or interrupted, does not
    app3 = App(FakeHAL(), classifier=ScriptedClassifier(bytes([REST] * 400), conf=hc.CONF_MIN_Q14 - 1))
    app3.start(hc.SAFE_POSTURE_DD)
    app3.fault(FAULT_SIGNAL)
    windows(app3, 4 * hc.HOLD_EXIT_REST_WINDOWS)
    assert app3.hold


def test_a_calibrated_rest_threshold_raises_the_exit_floor():
    from handfakes import FakeModel

    class Cal(FakeModel):
        conf_min_q14 = (12000, 8000, 8000, 8000, 8000)
    clf = ScriptedClassifier(bytes([REST]), model=Cal())
    app = App(FakeHAL(), classifier=clf)
    assert app.motion.conf == 12000
    app = App(FakeHAL(), cfg=hc.Config(CONF_MIN_Q14=0), classifier=ScriptedClassifier(bytes([REST])))
    assert app.motion.conf == 1                      # a gate without a floor: the exit keeps one


# --- HIL never drives the board's servos unless configured -----------------------

def _sim_board(cfg=None):
    from hal_sim.faults import SimBoard, SimLink
    from hal_sim.session import load_weights
    from hal_sim.world import World
    world = World(seed=4)
    world.set_gesture("open")                       # the user's first movement: live
    sb = SimBoard(world, load_weights(), cfg=cfg)
    sb.link = SimLink(world, 64)
    sb.boot()
    sb.run_windows(30)
    world.set_gesture("rest")
    sb.run_windows(30)
    assert all(s.pulse_us > 0 for s in sb.world.hand.servos)     # live
    return sb


def _hil(sb, rest_s, grasp_s, then="vanish"):
    """A HIL run whose host's subject rests `rest_s` then grasps `grasp_s`;
    `then`: "vanish" or "run" (the host sends SET_MODE RUN)."""
    from hal_sim.faults import HilHost
    from hal_sim.world import World
    host = World(seed=8)
    host.set_gesture("rest")
    host.schedule_gesture(int(rest_s * host.fs), "grasp")
    if then == "run":
        enc = F.Encoder()
        then = bytes(enc.buf[:enc.frame(F.C_SET_MODE, bytes([F.MODE_RUN]))])
    sb.link.host = HilHost(host, sb.world, 64, int((rest_s + grasp_s) * host.fs) // 64, then=then)
    sb.link.send(F.C_SET_MODE, bytes([F.MODE_HIL]))
    sb.step()                                        # the whole HIL run


def test_a_host_in_hil_neither_moves_the_board_nor_leaves_its_hold():
    """Finding: any host sends SET_MODE HIL; its synthetic rest released the
    board's hold and its synthetic grasp closed the real fingers 105 degrees.
    With HIL_DRIVES_SERVOS = 0 (default) the HIL app's commands are computed
    and reported but the physical servos stay, and the board stays on hold."""
    sb = _sim_board()
    sb.app.fault(2)
    held = list(sb.app.angles)
    pulses = [s.pulse_us for s in sb.world.hand.servos]
    _hil(sb, 1.5, 2.5, then="run")
    assert sb.board.mode == F.MODE_RUN and sb.app.hold and list(sb.app.angles) == held
    assert [s.pulse_us for s in sb.world.hand.servos] == pulses
    assert sb.world.hand.servos[1].angle == pytest.approx(held[1] / 10.0, abs=1.0)
    sb.run_windows(20)                               # the board's own user rests
    assert list(sb.app.angles) == held


def test_hil_drives_the_board_only_when_configured():
    sb = _sim_board(hc.Config(HIL_DRIVES_SERVOS=1))
    before = list(sb.app.angles)
    _hil(sb, 0.5, 2.0)
    assert sb.app.angles[1] - before[1] > 300        # the bench's HIL closed the fingers
    assert sb.app.hold                               # the host went away: hold


def test_hil_flag_is_validated():
    for v in (-1, 2, "1"):
        with pytest.raises(ValueError, match="HIL_DRIVES_SERVOS"):
            hc.check(hc.Config(HIL_DRIVES_SERVOS=v))


# --- boot without a valid posture record ------------------------------------------

def test_boot_without_a_record_commands_no_opening_until_the_users_first_movement():
    """Finding: with no valid record the board commanded SAFE_POSTURE_DD at
    once: a grasp held through a lost record opened by up to 105 degrees.
    Now the servos get no pulses (limp, they stay), nothing is recorded, a
    close while an FSR reads contact keeps them limp, and the first OPEN
    makes them live at SAFE_POSTURE_DD."""
    hal = FakeHAL()
    hal.posture_store = FL.MemStore()
    hal.fsr[1] = 2500                                # the fingers press something
    clf = ScriptedClassifier(bytes([REST] * 20 + [GRASP] * 40 + [OPEN] * 10))
    app = App(hal, classifier=clf)
    app.start()
    assert list(hal.pulse) == [0, 0, 0] and hal.posture_store.writes == 0
    windows(app, 60)                                 # rest, then a close with contact
    assert list(hal.pulse) == [0, 0, 0] and hal.pulse_max[1] == -1
    assert hal.posture_store.writes == 0 and not app.servos.started
    windows(app, 3)                                  # the user opens: live
    assert app.servos.started and hal.posture_store.writes == 1
    assert app.angles[1] <= hc.SAFE_POSTURE_DD[1] and hal.pulse[1] > 0


def test_boot_without_a_record_goes_live_on_a_close_with_nothing_touched():
    hal = FakeHAL()
    clf = ScriptedClassifier(bytes([REST] * 5 + [GRASP] * 20))
    app = App(hal, classifier=clf)
    app.start()
    windows(app, 6)
    assert list(hal.pulse) == [0, 0, 0] and not app.servos.started
    windows(app, 1)                                  # the grasp decision, no contact
    assert app.servos.started and app.angles[1] > hc.SAFE_POSTURE_DD[1]


BOOT_LOCKED = r"""
from handfakes import FakeHAL, ScriptedClassifier, run_locked
from device.app import App
hal = FakeHAL()
hal.fsr[1] = 4000
app = App(hal, classifier=ScriptedClassifier(bytes([0] * 5 + [2] * 30 + [1] * 10 + [2] * 200)))
app.start()
run_locked(app, 2)
run_locked(app, 60)
a = list(app.angles)
app.fault(4)
run_locked(app, 90)
print(app.servos.started, app.hold, app.faults, app.motion.relief[2], hal.pulse_writes, a == list(app.angles))
"""


@pytest.mark.mcu(targets=mpy.UNIX + mpy.MPY_BOARDS)
def test_limp_boot_going_live_relief_and_hold_allocate_nothing():
    """Under heap_lock on the real interpreters: a limp boot, going live on
    OPEN, the grip relief of an FSR reading high, a signal hold."""
    out = run_micropython(BOOT_LOCKED, extra_path=[STANDINS]).split()
    assert out[0] == "True" and out[1] == "True" and out[2] == "1" and out[5] == "True"
    assert int(out[4]) > 3 * 50
