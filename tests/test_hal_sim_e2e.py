"""End-to-end: the unchanged device application (device.app.App) on the
simulated world, with the shipped weights (or the weights module named by
the HAL_SIM_WEIGHTS environment variable, to try a fresh `trainer fit`).
Behaviour, not figures to the decimal."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from device import config, hand_config
from hal_sim import session
from hal_sim.scenario import Scenario
from hal_sim.world import World

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WEIGHTS = os.environ.get("HAL_SIM_WEIGHTS") or None
NAMES = config.CLASS_NAMES
GRASP = NAMES.index("grasp")


@pytest.fixture(scope="module")
def model():
    return session.load_weights(WEIGHTS)


def _run(model, script, seed=1, obj="default", with_log=False, subject="easy"):
    """The hand's behaviour on the easy subject (the default subject's anatomy,
    clean steady contractions): these tests are about the hand, not the
    classifier's realism (that is test_default_subject_is_realistic_not_perfect)."""
    sc = Scenario.parse(script, fs=model.fs) if isinstance(script, str) else script
    kw = {} if obj == "default" else {"obj": obj}
    world = World(seed=seed, scenario=sc, fs=model.fs, subject=subject, **kw)
    app, log = session.run_inprocess(world, sc.seconds, model=model)
    return (world, app, log.arrays(), log) if with_log else (world, app, log.arrays())


@pytest.fixture(scope="module")
def default_run(model):
    world, app, a, log = _run(model, Scenario(fs=model.fs), with_log=True)
    return world, app, a, session.summarize(world, log, NAMES, 1.0)


def test_default_session_decisions_follow_the_script(default_run):
    world, app, a, res = default_run
    assert res["decision_accuracy"] >= 0.9, res
    assert res["onsets_missed"] <= 1, res
    assert res["servo_limit_violations"] == 0 and res["slew_violations"] == 0
    assert res["motor_overvolt_ms"] == 0
    assert res["hold_windows"] == 0
    # every scripted gesture was decided at some point
    assert set(np.unique(a["decision"])) == set(range(len(NAMES)))


def test_default_subject_is_realistic_not_perfect(model):
    """The calibrated default subject: the hand follows most of the script,
    but like a real user it makes mistakes (the realism figures themselves
    are in benchmarks/sim_realism.py)."""
    world = World(seed=1, scenario=Scenario(fs=model.fs), fs=model.fs, prompted=True)  # as python -m hal_sim
    app, log = session.run_inprocess(world, world.scenario.seconds, model=model)
    a = log.arrays()
    res = session.summarize(world, log, NAMES, 1.0)
    assert 0.6 <= res["decision_accuracy"] < 0.99, res
    assert res["decision_accuracy_all_windows"] < 0.9, res
    assert res["median_onset_delay_ms"] > 200                # the user reacts to the prompt first
    assert res["raw_accuracy"] < 0.99                      # the classifier itself errs too
    assert res["false_movements"] <= 3                       # the calibrated control starts few unintended ones
    assert res["servo_limit_violations"] == 0 and res["hold_windows"] == 0
    assert len(set(np.unique(a["decision"]))) >= 4


def test_servos_stay_inside_their_travel(default_run):
    world, app, a, res = default_run
    cfg = hand_config
    for i in range(3):
        assert a["angle_deg"][:, i].min() >= cfg.SERVO_MIN_DD[i] / 10 - 1e-6
        assert a["angle_deg"][:, i].max() <= cfg.SERVO_MAX_DD[i] / 10 + 1e-6
    assert 0 <= a["angle_deg"][:, 2].min() and a["angle_deg"][:, 2].max() <= 180


def test_grasp_closes_until_the_object_is_held_and_motors_respond(model):
    world, app, a = _run(model, "rest:1,grasp:3")
    t = a["t"] / world.fs
    assert a["vibration"][t < 1.0].max() == 0 and a["force_n"][t < 1.0].max() == 0
    assert world.hand.holding
    assert min(world.forces) > 0.3
    assert min(world.vibration) > 0.1
    # stopped by the object: not fully closed, and not squeezing further at the end
    assert world.hand.closure(1) < 0.9
    last = t > t[-1] - 1.0
    assert np.ptp(a["angle_deg"][last, 1]) < 1.0
    # the motors follow contact: vibrating within 100 ms of the first force
    touch = t[np.argmax(a["force_n"].max(axis=1) > 0.3)]
    buzz = t[np.argmax(a["vibration"].max(axis=1) > 0.1)]
    assert touch > 1.0 and 0 <= buzz - touch <= 0.1


def test_grasp_without_an_object_closes_fully_without_vibration(model):
    world, app, a = _run(model, "rest:1,grasp:2.5", obj=None)
    assert world.hand.closure(1) > 0.95 and world.hand.closure(0) > 0.95
    assert a["vibration"].max() == 0 and not world.hand.holding


def test_rest_stops_a_movement_where_it_is(model):
    world, app, a = _run(model, "rest:1,grasp:0.45,rest:2,wrist_cw:0.5,rest:1.5", obj=None)
    t = a["t"] / world.fs
    start = hand_config.SAFE_POSTURE_DD[1] / 10
    closed = hand_config.CLOSED_DD[1] / 10
    rest1 = (t > 2.5) & (t < 3.4)
    f = a["angle_deg"][rest1, 1]
    assert start + 5 < f.min() and f.max() < closed - 5        # stopped part-way
    assert np.ptp(f) < 0.5                                      # and stays there
    w = a["angle_deg"][t > 4.9, 2]
    assert 95 < w.min() and w.max() < 175 and np.ptp(w) < 0.5


def test_wrist_turns_to_its_limits_and_no_further(model):
    world, app, a = _run(model, "rest:0.5,wrist_cw:3,wrist_ccw:3.5,rest:0.5", obj=None)
    w = a["angle_deg"][:, 2]
    assert w.max() >= 175 and w.min() <= 5
    assert w.min() >= 0 and w.max() <= 180
    assert world.servo_limit_violations == 0


def test_set_gesture_drives_the_hand(model):
    """The pseudo-board's path: the user follows a prompt, not the script."""
    sc = Scenario([("rest", 10.0)], fs=model.fs)
    world = World(seed=3, scenario=sc, fs=model.fs, obj=None, subject="easy")
    from device.app import App
    from hal_sim.hal import SimHAL
    app = App(SimHAL(world, block=model.hop), model=model)
    app.start()
    while world.seconds < 1.0:
        app.step()
    assert app.decision == config.REST
    world.set_gesture("grasp")
    while world.seconds < 3.0:
        app.step()
    assert app.decision == GRASP and world.hand.closure(1) > 0.9
    world.set_gesture(None)
    while world.seconds < 4.0:
        app.step()
    assert app.decision == config.REST


def test_same_decisions_under_cpython_and_micropython(model):
    try:
        from hal_sim import bridge
    except ImportError:
        pytest.skip("hal_sim.bridge not available")
    script = "rest:1,grasp:1.5,rest:1,open:1,wrist_cw:1,rest:0.8,wrist_ccw:1,rest:0.7"
    w1 = World(seed=4, scenario=Scenario.parse(script, fs=model.fs), fs=model.fs)
    _, log1 = session.run_inprocess(w1, w1.scenario.seconds, model=model)
    w2 = World(seed=4, scenario=Scenario.parse(script, fs=model.fs), fs=model.fs)
    log2 = bridge.run_session(w2, w2.scenario.seconds, weights=WEIGHTS, block=model.hop)
    a, b = log1.arrays(), log2.arrays()
    assert len(a["t"]) == len(b["t"]) > 200
    assert np.array_equal(a["t"], b["t"])
    assert np.array_equal(a["raw"], b["raw"]) and np.array_equal(a["decision"], b["decision"])
    assert np.array_equal(a["cmd_deg"], b["cmd_deg"]) and np.array_equal(a["duty"], b["duty"])
    assert w1.angles == w2.angles and w1.forces == w2.forces


# --- the command line ---

def _cli(*args, timeout=120):
    env = dict(os.environ)
    return subprocess.run([sys.executable, "-m", "hal_sim", *args], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=timeout)


def _w():
    return ["--weights", WEIGHTS] if WEIGHTS else []


def test_cli_json_and_plot(tmp_path):
    png = tmp_path / "timeline.png"
    p = _cli("--fast", "--seed", "1", "--seconds", "8", "--json", "--plot", str(png), *_w())
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout.strip().splitlines()[-1])
    for key in ("decision_accuracy", "median_onset_delay_ms", "sim_seconds", "wall_seconds",
                "servo_limit_violations"):
        assert key in res
    assert res["sim_seconds"] == pytest.approx(8.0, abs=0.05)
    assert res["servo_limit_violations"] == 0 and res["slew_violations"] == 0   # no jumps, ever
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20000


def test_cli_progress_and_summary_without_json():
    p = _cli("--fast", "--seconds", "3", *_w())
    assert p.returncode == 0, p.stderr
    assert "script" in p.stderr and "decision" in p.stderr
    assert "decision accuracy" in p.stdout and "onset delay" in p.stdout and "final" in p.stdout


def test_cli_replays_a_recording(tmp_path):
    from hal_sim.recordings import simulate_recording
    from host.recording import save_recording
    f = tmp_path / "rec.npz"
    save_recording(f, simulate_recording(2002, subject="easy", reps=1, hold_s=1.5, rest_s=1.0))
    p = _cli("--fast", "--json", "--replay", str(f), *_w())
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout.strip().splitlines()[-1])
    assert res["replay"] == str(f) and res["decision_accuracy"] >= 0.8


@pytest.mark.parametrize("args, needle", [
    (["--script", "jump:1"], "jump"),
    (["--replay", "/nonexistent/rec.npz"], "/nonexistent/rec.npz"),
    (["--weights", "/nonexistent/w.py"], "/nonexistent/w.py"),
    (["--seconds", "-1"], "--seconds"),
])
def test_cli_bad_input_is_named(args, needle):
    p = _cli("--fast", *args)
    assert p.returncode == 2
    assert needle in p.stderr
