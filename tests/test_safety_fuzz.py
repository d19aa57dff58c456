"""The stateful safety fuzzer (hal_sim.fuzz): its invariant checks can fail,
and a derandomized short search over the real App, board loop, posture store
and link finds no violation.

The short search is parametrised by invariant; a violation fails the suite
with its shrunk sequence (the evidence cannot be skipped).
"""

import pytest

from device.link import frames as F
from device import hand_config as HC
from hal_sim import fuzz
SHORT_RULES = 30            # rules per sequence
SHORT_SEQUENCES = 10        # sequences per invariant: 300 rules each


# --- the monitor flags each invariant (synthetic event streams) -------------------

@pytest.fixture
def rig():
    """Servos live from a settled record at SAFE_POSTURE_DD (a boot without
    a record leaves them limp, and a limp servo's first pulse is not a step:
    test_monitor_lets_a_servo_left_limp_at_boot_go_live_only_at_a_movement)."""
    return fuzz.Rig(record=HC.SAFE_POSTURE_DD)


def _pulse_us(i, dd):
    p0, p180 = HC.SERVO_PULSE_0_US[i], HC.SERVO_PULSE_180_US[i]
    return p0 + (p180 - p0) * dd // 1800


def _found(rig):
    return [v.invariant for v in rig.monitor.found]


def _step(rig, events, hold_before=False, hold_after=False):
    rig.monitor.step(rig.hal, events, hold_before, hold_after, True, False)
    for e in events:
        if e[0] == "pulse" and e[2] > 0:
            rig.hal.angle[e[1]] = rig.hal.angle_dd(e[1], e[2])


def test_a_clean_session_has_no_violation(rig):
    rig.windows(1)                      # the user rests at the entry (device.hand.motion, Entry)
    rig.set_output(2, 16384)            # grasp until the force limit
    rig.windows(40)
    rig.set_output(rig.monitor.rest, 16384)
    rig.windows(20)
    rig.reset()
    rig.windows(5)
    assert rig.hal.force(0) >= HC.FORCE_CONTACT_MN and rig.monitor.found == []


def test_monitor_flags_a_jump(rig):
    _step(rig, [("window", 2, 16384, True), ("pulse", 1, _pulse_us(1, 900))])
    assert _found(rig) == ["slew_step"]


def test_monitor_flags_a_hold_left_on_low_confidence_rest(rig):
    _step(rig, [("window", 2, 16384, True)], hold_after=True)
    for _ in range(HC.HOLD_EXIT_REST_WINDOWS - 1):
        _step(rig, [("window", 0, 16384, True)], True, True)
    _step(rig, [("window", 0, rig.monitor.floor - 1, True)], True, False)
    assert _found(rig) == ["hold_exit_by_rest_rule"]


def test_monitor_accepts_the_rest_rule(rig):
    _step(rig, [("window", 2, 16384, True)], hold_after=True)
    for _ in range(HC.HOLD_EXIT_REST_WINDOWS - 1):
        _step(rig, [("window", 0, 16384, True)], True, True)
    _step(rig, [("window", 0, rig.monitor.floor, True)], True, False)
    assert _found(rig) == []


def test_monitor_flags_motion_on_hold_and_without_the_classifier(rig):
    a = int(rig.monitor.last[1])
    _step(rig, [("window", 2, 16384, True), ("pulse", 1, _pulse_us(1, a + 40))], True, True)
    assert _found(rig) == ["still_on_hold"]
    rig.monitor.found.clear()
    _step(rig, [("pulse", 1, _pulse_us(1, a + 80))])            # no board window in the step
    assert _found(rig) == ["motion_by_board_classifier"]
    rig.monitor.found.clear()
    _step(rig, [("window", 0, 16384, True)] * 30 + [("pulse", 1, _pulse_us(1, a + 120))])
    assert _found(rig) == ["motion_by_board_classifier"]       # closing with only rest asked for


def test_monitor_flags_closing_at_the_force_limit(rig):
    a = fuzz.CONTACT_DD[0] + 460        # about 6 N on the thumb region
    rig.hal.angle[0] = a
    rig.monitor.last[0] = a
    assert rig.hal.force(0) >= HC.GRIP_FORCE_LIMIT_MN
    _step(rig, [("window", 2, 16384, True), ("pulse", 0, _pulse_us(0, a + 40))])
    assert _found(rig) == ["grip_force_limit"]


def test_monitor_lets_a_servo_left_limp_at_boot_go_live_only_at_a_movement(rig):
    rig.windows(1)                      # the user rests at the entry
    rig.set_output(2, 16384)
    rig.windows(40)
    rig.monitor.boot(rig.hal)                           # a boot that leaves the servos limp
    _step(rig, [("window", 0, 16384, True)] * 3)        # power-up over: rest, no pulses
    safe = HC.SAFE_POSTURE_DD
    _step(rig, [("window", 0, 16384, True), ("pulse", 2, _pulse_us(2, safe[2] + 300))])
    assert _found(rig) == ["motion_by_board_classifier"]     # live without a movement of the user
    rig.monitor.found.clear()
    _step(rig, [("window", 2, 16384, True), ("pulse", 1, _pulse_us(1, safe[1]))])
    assert _found(rig) == ["no_opening_at_power_up"]         # live by opening a hand holding the object
    rig.monitor.found.clear()
    _step(rig, [("window", 1, 16384, True), ("pulse", 0, _pulse_us(0, safe[0]))])
    assert _found(rig) == []                                 # the user opened: no jump counted


def test_monitor_flags_a_feed_after_a_failed_window(rig):
    _step(rig, [("window", 2, 16384, True), ("raise", "servo"), ("feed",)])
    assert _found(rig) == ["no_feed_after_failed_window"]


def test_monitor_flags_an_opening_at_power_up(rig):
    rig.windows(1)                      # the user rests at the entry
    rig.set_output(2, 16384)
    rig.windows(40)
    assert rig.hal.force(1) >= HC.FORCE_CONTACT_MN
    rig.monitor.boot(rig.hal)
    _step(rig, [("pulse", 1, _pulse_us(1, int(rig.monitor.last[1]) - 300))])
    assert "no_opening_at_power_up" in _found(rig)


# --- the short search ----------------------------------------------------------------

@pytest.mark.parametrize("invariant", fuzz.INVARIANTS)
def test_short_safety_fuzz_finds_no_violation(invariant):
    """A derandomized hypothesis search (settings(derandomize=True,
    deadline=None)) of SHORT_SEQUENCES x SHORT_RULES rules asserting
    `invariant`; benchmarks/safety_fuzz.py is the long run."""
    rules, sequences, seq, v = fuzz.search(invariant, SHORT_SEQUENCES * SHORT_RULES, None, SHORT_RULES)
    if v is None:
        assert rules >= SHORT_SEQUENCES * SHORT_RULES // 2 and sequences >= SHORT_SEQUENCES // 2
        return
    _, small, w = fuzz.minimize(seq, invariant, budget=60)
    pytest.fail("%s; minimal sequence %r" % (w or v, small))


# minimal sequences of the hazards issue 22 found on the landed main (and the fuzzer
# finds): replayed on a fresh rig, each must leave its invariant intact
KNOWN_HAZARDS = [
    ("hold_exit_by_rest_rule", [["stall", 400, 2], ["classifier", 3, 6000, 20]]),   # low confidence = rest
    ("hold_exit_by_rest_rule", [["hil", "rest", 23, 2000, False, 5], ["rest", 4, 16384],
                                ["classifier", 4, 0, 10]]),                         # a HIL run's rest
    ("motion_by_board_classifier", [["hil", "grasp", 34, 2000, False, 1]]),        # HIL drives the servos
    ("grip_force_limit", [["classifier", 2, 12000, 24], ["hil", "grasp", 38, 0, True, 1]]),
    ("no_feed_after_failed_window", [["driver_fault", "fsr", 5, 1]]),
    ("no_feed_after_failed_window", [["driver_fault", "servo", 5, 1]]),
    ("slew_step", [["classifier", 2, 16384, 12], ["cut_next_store_write", 5], ["classifier", 2, 16384, 12],
                   ["power_cut", 3]]),                                              # a torn record
    ("no_opening_at_power_up", [["classifier", 2, 16384, 30], ["corrupt_store", "erased", 0], ["power_cut", 3]]),
    ("no_opening_at_power_up", [["classifier", 2, 16384, 30], ["corrupt_store", "bitflip", 37],
                                ["power_cut", 3]]),
    ("no_opening_at_power_up", [["classifier", 2, 16384, 30], ["flash_full", True], ["classifier", 0, 16384, 30],
                                ["classifier", 2, 16384, 5], ["power_cut", 3]]),    # a full flash, unseen
]


@pytest.mark.parametrize("invariant,sequence", KNOWN_HAZARDS,
                         ids=["%s-%d" % (h[0], i) for i, h in enumerate(KNOWN_HAZARDS)])
def test_known_hazard_sequence_keeps_its_invariant(invariant, sequence):
    v = fuzz.replay(sequence, (invariant,))
    assert v is None, v


def test_the_fuzzer_sends_every_link_command():
    """The rules cover every command of device.link.frames."""
    import inspect
    src = inspect.getsource(fuzz)
    for name in ("C_GET_INFO", "C_START_STREAM", "C_STOP_STREAM", "C_SET_MODE", "C_SIM_GESTURE",
                 "C_LOAD_WEIGHTS", "C_KEEPALIVE", "C_EMG_IN", "C_FSR_IN"):
        assert hasattr(F, name) and ("F." + name) in src, name


@pytest.mark.parametrize("argv,text", [(["--steps", "0"], "--steps"), (["--seed", "x"], "--seed")])
def test_safety_fuzz_command_line_mistakes_are_one_line_and_exit_2(argv, text, capsys):
    import importlib.util
    from mpy import ROOT
    spec = importlib.util.spec_from_file_location("bench_safety_fuzz", ROOT / "benchmarks" / "safety_fuzz.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    with pytest.raises(SystemExit) as e:
        mod.main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2 and text in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
