"""Decision smoothing, gesture -> motion, force limit, proportional speed (device/hand/control.py)."""

import sys
from array import array
from pathlib import Path

import pytest

from device import hand_config as hc
from device.hand.control import SPEED_MAX_Q8, Hand, Smoother, Speed, actions_for
from device.hand.servo import Servos
from handfakes import FakeHAL

REST, OPEN, GRASP, CW, CCW = range(5)
HOP_US = 32000
HI = 16000      # confident
LO = 4000       # below any sensible threshold


def feed(sm, seq, conf=HI):
    return [sm.step(c, conf) for c in seq]


# --- Smoother ---------------------------------------------------------------

@pytest.mark.parametrize("n,k", [(1, 1), (3, 2), (5, 3), (7, 3), (9, 5)])
def test_onset_takes_k_windows_and_release_ceil_half_n(n, k):
    sm = Smoother(5, REST, n, k, 9830)
    out = feed(sm, [REST] * 10 + [GRASP] * 20 + [REST] * 10)
    onset = out.index(GRASP, 10) - 10 + 1          # windows of grasp until it is decided
    assert onset == k
    release = out.index(REST, 10 + k) - 30 + 1     # rest windows until it stops
    assert release == (n + 1) // 2
    assert out[-1] == REST


def test_single_stray_window_neither_starts_nor_stops():
    sm = Smoother(5, REST, 5, 3, 9830)
    out = feed(sm, [REST, GRASP, REST, REST, OPEN, REST])
    assert set(out) == {REST}
    feed(sm, [GRASP] * 5)
    assert sm.out == GRASP
    out = feed(sm, [REST, GRASP, OPEN, GRASP, GRASP])
    assert out == [GRASP] * 5                      # one or two strays keep the majority


def test_low_confidence_counts_as_rest():
    sm = Smoother(5, REST, 5, 3, 9830)
    out = [sm.step(GRASP, 9829) for _ in range(10)]
    assert set(out) == {REST}
    assert sm.gated == REST
    out = [sm.step(GRASP, 9830) for _ in range(3)]
    assert out[-1] == GRASP


def test_switch_between_movements_needs_loss_of_majority_and_onset():
    sm = Smoother(5, REST, 5, 3, 0)
    feed(sm, [GRASP] * 6)
    assert feed(sm, [OPEN] * 4) == [GRASP, GRASP, OPEN, OPEN]
    sm = Smoother(5, REST, 5, 4, 0)                 # onset slower than release
    feed(sm, [GRASP] * 6)
    assert feed(sm, [OPEN] * 5) == [GRASP, GRASP, REST, OPEN, OPEN]


def test_reset_forgets():
    sm = Smoother(5, REST, 5, 1, 0)
    feed(sm, [CW] * 4)
    sm.reset()
    assert sm.out == REST and list(sm.counts) == [5, 0, 0, 0, 0]


@pytest.mark.parametrize("args,word", [
    ((5, 0, 0, 3, 0), "VOTE_N"), ((5, 0, 3, 4, 0), "ONSET_K"), ((5, 0, 3, 2, 20000), "CONF_MIN"),
    ((5, 5, 3, 2, 0), "rest"),
])
def test_smoother_rejects_bad_parameters(args, word):
    with pytest.raises(ValueError, match=word):
        Smoother(*args)


def test_smoother_rejects_out_of_range_class():
    sm = Smoother(5, REST, 3, 1, 0)
    with pytest.raises(ValueError, match="class index 7"):
        sm.step(7, HI)


def test_actions_by_class_name():
    acts, rest = actions_for(("open", "rest", "grasp"), hc)
    assert rest == 1 and list(acts) == [hc.ACTION_OPEN, hc.ACTION_STOP, hc.ACTION_CLOSE]
    with pytest.raises(ValueError, match="'pinch'"):
        actions_for(("rest", "pinch"), hc)
    with pytest.raises(ValueError, match="no 'rest' class"):
        actions_for(("open", "grasp"), hc)


def test_evidence_onset_is_sooner_for_confident_windows_than_doubtful_ones():
    thr = 2 * 16384
    sm = Smoother(5, REST, 7, 1, 0, thr)
    out = feed(sm, [REST] * 5 + [GRASP] * 10, conf=16384)      # 2 full-confidence windows
    assert out.index(GRASP) - 5 + 1 == 2
    sm.reset()
    out = feed(sm, [REST] * 5 + [GRASP] * 10, conf=8192)       # 4 windows at 0.5
    assert out.index(GRASP) - 5 + 1 == 4
    sm.reset()
    # evidence survives one stray window (it only loses that window's confidence)
    out = feed(sm, [GRASP, GRASP, OPEN, GRASP, GRASP], conf=12000)
    assert out[-2:] == [REST, GRASP] and REST == out[2]


def test_evidence_onset_is_reset_by_rest_and_cleared_at_each_onset():
    sm = Smoother(5, REST, 5, 1, 0, 3 * 16384)
    feed(sm, [GRASP, GRASP], conf=16384)
    feed(sm, [REST, REST], conf=16384)                 # taken off again
    assert list(sm.ev) == [0] * 5
    out = feed(sm, [GRASP] * 3, conf=16384)
    assert out == [REST, REST, GRASP]
    sm2 = Smoother(5, REST, 5, 1, 0, 3 * 16384)
    feed(sm2, [OPEN] * 3, conf=16384)
    assert sm2.out == OPEN and list(sm2.ev) == [0] * 5  # cleared at the onset
    with pytest.raises(ValueError, match="onset evidence"):
        Smoother(5, REST, 5, 1, 0, -1)


# --- Hand -------------------------------------------------------------------

def make_hand(cfg=hc):
    hal = FakeHAL()
    s = Servos(hal, cfg, HOP_US)
    s.start(cfg.SAFE_POSTURE_DD)
    return Hand(cfg, s, HOP_US), s, hal


NOFORCE = array("i", [0, 0, 0])


def run(hand, s, action, n, forces=NOFORCE, q=256):
    for _ in range(n):
        hand.update(action, forces, q)
        s.update()


def test_grasp_closes_to_the_closed_limit_at_configured_speed():
    hand, s, _ = make_hand()
    step = (hc.CLOSE_SPEED_DDPS * HOP_US + 500000) // 1000000
    run(hand, s, hc.ACTION_CLOSE, 1)
    assert s.pos[1] - hc.SAFE_POSTURE_DD[1] == step
    run(hand, s, hc.ACTION_CLOSE, 200)
    assert list(s.pos[:2]) == list(hc.CLOSED_DD)
    assert s.pos[2] == hc.SAFE_POSTURE_DD[2]        # the wrist never moved


def test_open_reaches_open_limit_and_stop_holds_position():
    hand, s, _ = make_hand()
    run(hand, s, hc.ACTION_OPEN, 3)
    mid = list(s.pos)
    assert mid[0] < hc.SAFE_POSTURE_DD[0] and mid[1] < hc.SAFE_POSTURE_DD[1]
    run(hand, s, hc.ACTION_STOP, 10)
    assert list(s.pos) == mid                        # stops where it is
    run(hand, s, hc.ACTION_OPEN, 200)
    assert list(s.pos[:2]) == list(hc.OPEN_DD)


def test_wrist_turns_both_ways_within_limits():
    hand, s, _ = make_hand()
    run(hand, s, hc.ACTION_CW, 500)
    assert s.pos[2] == hc.WRIST_CW_DD
    run(hand, s, hc.ACTION_CCW, 500)
    assert s.pos[2] == hc.WRIST_CCW_DD


def test_force_limit_blocks_closing_while_grasp_is_held():
    hand, s, _ = make_hand()
    run(hand, s, hc.ACTION_CLOSE, 3)
    at = list(s.pos)
    f = array("i", [0, hc.GRIP_FORCE_LIMIT_MN, 0])
    run(hand, s, hc.ACTION_CLOSE, 1, forces=f)
    assert hand.limited and list(s.pos) == at
    run(hand, s, hc.ACTION_CLOSE, 20, forces=array("i", [0, 0, 0]))   # force fell: still held
    assert list(s.pos) == at
    run(hand, s, hc.ACTION_OPEN, 1, forces=f)        # opening is always allowed
    assert not hand.limited and s.pos[1] < at[1]


def test_slow_zone_near_the_limit():
    hand, s, _ = make_hand()
    p = s.pos[1]
    run(hand, s, hc.ACTION_CLOSE, 1, forces=array("i", [hc.GRIP_SLOW_MN, 0, 0]))
    slow = s.pos[1] - p
    full = (hc.CLOSE_SPEED_DDPS * HOP_US + 500000) // 1000000
    assert slow == max(1, full * (hc.GRIP_SLOW_PCT * 256 // 100) >> 8) and slow < full


def _speed(cfg=hc, rest=16 * 20, levels=(16 * 20, 16 * 300, 16 * 200, 16 * 100, 16 * 400)):
    return Speed(5, REST, (rest, levels), cfg)


def test_speed_fraction_follows_the_contraction_level_per_class():
    sp = _speed()
    grasp = 16 * 200                                 # the grasp's typical level: the configured speed
    assert sp.step(GRASP, array("i", [grasp] * 3)) == 256
    sp.reset()
    half = 16 * 20 + (grasp - 16 * 20) // 2
    assert sp.step(GRASP, array("i", [half] * 3)) == 128
    sp.reset()
    assert sp.step(GRASP, array("i", [16 * 20] * 3)) == hc.PROP_MIN_PCT * 256 // 100   # the floor
    sp.reset()
    assert sp.step(GRASP, array("i", [60000] * 3)) == SPEED_MAX_Q8                   # the ceiling
    sp.reset()
    assert sp.step(OPEN, array("i", [16 * 300] * 3)) == 256     # another class, its own level
    assert sp.step(REST, array("i", [16 * 300] * 3)) == 256     # rest: no motion to scale


def test_speed_level_is_smoothed_while_a_decision_runs_and_restarts_on_a_new_one():
    sp = _speed()
    lo, hi = array("i", [16 * 110] * 3), array("i", [16 * 200] * 3)
    q0 = sp.step(GRASP, lo)
    q1 = sp.step(GRASP, hi)                          # one strong window moves it a quarter
    assert q0 < q1 < 256 and sp.level == 16 * 110 + (16 * 90 >> 2)
    assert sp.step(OPEN, hi) == 256 * (16 * 180) // (16 * 280)   # a new decision starts afresh


def test_speed_is_constant_without_a_speed_block_or_with_proportional_off():
    for sp in (Speed(5, REST, None, hc), _speed(hc.Config(PROPORTIONAL=0))):
        assert sp.step(GRASP, array("i", [0] * 3)) == 256
        assert sp.step(GRASP, array("i", [60000] * 3)) == 256


def test_hand_step_scales_with_the_speed_fraction_and_never_exceeds_the_slew_step():
    full = (hc.WRIST_SPEED_DDPS * HOP_US + 500000) // 1000000
    slew = (hc.SERVO_SLEW_DDPS[2] * HOP_US + 500000) // 1000000
    steps = []
    for q in (0, 77, 128, 256, 512, SPEED_MAX_Q8, 10 ** 6):
        hand, s, _ = make_hand()
        p = s.pos[2]
        run(hand, s, hc.ACTION_CW, 1, q=q)
        steps.append(s.pos[2] - p)
    assert steps[0] == 1 and steps[2] == full * 128 >> 8 and steps[3] == full
    assert steps[4] == min(slew, full * 2) and steps[5] == steps[6] == slew
    assert steps == sorted(steps)
    for q in (256, SPEED_MAX_Q8):                    # open and close are capped the same way
        hand, s, _ = make_hand()
        start = list(s.pos)
        run(hand, s, hc.ACTION_CLOSE, 1, q=q)
        for i in (0, 1):
            assert abs(s.pos[i] - start[i]) <= s.step_max[i]


def test_fast_speed_does_not_close_faster_near_the_grip_limit():
    hand, s, _ = make_hand()
    p = s.pos[1]
    run(hand, s, hc.ACTION_CLOSE, 1, forces=array("i", [hc.GRIP_SLOW_MN, 0, 0]), q=SPEED_MAX_Q8)
    full = (hc.CLOSE_SPEED_DDPS * HOP_US + 500000) // 1000000
    assert s.pos[1] - p == max(1, full * (hc.GRIP_SLOW_PCT * 256 // 100) >> 8)
    run(hand, s, hc.ACTION_CLOSE, 1, forces=array("i", [0, hc.GRIP_FORCE_LIMIT_MN, 0]), q=SPEED_MAX_Q8)
    at = list(s.pos)
    run(hand, s, hc.ACTION_CLOSE, 5, q=SPEED_MAX_Q8)  # limited: no closing at any speed
    assert list(s.pos) == at


def test_tuning_benchmark_metrics_on_a_perfect_stream():
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    import control_tuning as ct
    names = ("rest", "open", "grasp", "wrist_cw", "wrist_ccw")
    truth = [REST] * 20 + [GRASP] * 20 + [REST] * 20 + [CW] * 20
    stream = [(y, y, 16000) for y in truth]
    r = ct.evaluate([(names, stream)], 32.0, 5, 3, 8192)
    assert r["onset_ms"] == 3 * 32.0 and r["release_ms"] == 3 * 32.0
    assert r["false_per_min"] == 0 and r["miss_pct"] == 0
    noisy = list(stream)
    noisy[5] = (REST, OPEN, 16000)                  # one stray window in rest
    raw = ct.evaluate([(names, noisy)], 32.0, 1, 1, 0)
    smooth = ct.evaluate([(names, noisy)], 32.0, 5, 3, 0)
    assert raw["false_per_min"] > 0 and smooth["false_per_min"] == 0
