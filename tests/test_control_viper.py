"""The viper twin of `Hand.update` (`device/hand/control_viper.py`, the default on
MicroPython ports with viper) gives the same servo targets, force-limit state
and speed scale as the pure-Python update, heap locked, on every MicroPython
target: every action (and one that is none), forces below, at and above the
slow and limit thresholds (and negative), positions written straight in
(outside the travel, negative), `stop()` between updates, speed fractions
below 0, inside and above 0..SPEED_MAX_Q8 (the slew step caps the fast ones);
and `Speed.step` allocation-free (a memoryview of activity as the classifier
gives it)."""

import pytest

from mpy import ROOT, run_micropython

STANDINS = ROOT / "tests" / "standins"

SCRIPT = r"""
from array import array
from micropython import heap_lock, heap_unlock
from device import hand_config as hc
from device.hand.control import Hand, Speed, _twin
from device.hand.servo import Servos
from handfakes import FakeHAL


def make(cfg, fast):
    s = Servos(FakeHAL(), cfg, 32000)
    s.start(cfg.SAFE_POSTURE_DD)
    h = Hand(cfg, s, 32000)
    if not fast:
        h._fast = None
    return h, s


FORCES = (-700, 0, 1999, 2000, 2001, 4999, 5000, 5001, 99999)
ACTS = (0, 1, 2, 3, 4, 2, 2, 1, 7)


def run(cfg):
    hv, sv = make(cfg, True)
    hp, sp = make(cfg, False)
    feats = array("i", bytes(4 * 12))
    act = memoryview(feats)[6:9]
    speed = Speed(5, 0, (16 * 20, (16 * 20, 16 * 300, 16 * 200, 16 * 100, 16 * 400)), cfg)
    seed = 11
    same = 0
    limited = 0
    for rep in range(400):
        seed = (seed * 75 + 74) % 65537
        a = ACTS[seed % 9]
        fr = array("i", [FORCES[(seed >> 4) % 9], FORCES[(seed >> 7) % 9], FORCES[(rep + seed) % 9]])
        for c in range(3):
            seed = (seed * 75 + 74) % 65537
            feats[6 + c] = seed % 9000               # Q4 activity around the proportional range
        seed = (seed * 75 + 74) % 65537
        q = seed % 1200 - 60 if rep % 3 else -1
        if rep % 29 == 3:
            for i in range(3):
                sv.pos[i] = sp.pos[i] = (seed >> i) % 2400 - 300     # outside the travel too
        if rep % 31 == 9:
            hv.stop()
            hp.stop()
        heap_lock()
        try:
            if q < 0:
                q = speed.step(seed % 5, act)
            hv.update(a, fr, q)
            hp.update(a, fr, q)
        finally:
            heap_unlock()
        limited += hp.limited
        same += (list(sv.target) == list(sp.target) and hv.limited == hp.limited
                 and hv.scale_q8 == hp.scale_q8)
        sv.update()
        sp.update()
    return hv._fast is not None, same, limited


def evidence():
    from device.hand.control import Smoother
    sm = Smoother(5, 0, 7, 1, 0, 2 * 16384)
    seed = 5
    starts = 0
    heap_lock()
    try:
        for rep in range(300):
            seed = (seed * 75 + 74) % 65537
            prev = sm.out
            d = sm.step((rep // 12) % 5 if seed % 7 else seed % 5, seed % 16385)
            starts += d != prev and d != 0
    finally:
        heap_unlock()
    return starts


print("fast", _twin() is not None)
print("evidence_starts", evidence())
print("default", *run(hc))
print("slow_slew", *run(hc.Config(SERVO_SLEW_DDPS=(1600, 2100, 1000))))
"""


@pytest.mark.mcu
def test_viper_hand_update_equals_python():
    lines = run_micropython(SCRIPT, extra_path=[STANDINS]).strip().splitlines()
    assert lines[0] == "fast True"
    name, starts = lines[1].split()        # the evidence onset ran heap-locked, and started movements
    assert name == "evidence_starts" and int(starts) > 5
    lines = lines[1:]
    for ln in lines[1:]:
        name, used, same, limited = ln.split()
        assert (used, same) == ("True", "400"), ln
        assert int(limited) > 10            # the force limit was reached
    assert len(lines) == 3
