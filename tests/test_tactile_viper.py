"""The viper twins of `Tactile.sense` / `Tactile.drive`'s arithmetic
(`device/hand/tactile_viper.py`, the default on MicroPython ports with viper) give
the same raw counts, forces, motor voltages, duties, contact/kick state and
HAL writes as the pure-Python code, heap locked (but for the sense() that raises), on every MicroPython target:
readings over the whole FSR range (at the calibration points, the ends and a
bad reading that raises mid-sweep), forces written straight in (negative,
around contact/release/saturation), the kick running out, two
configurations (the default and a 10-bit FSR with a long kick and a flat
calibration segment)."""

import pytest

from mpy import ROOT, run_micropython

STANDINS = ROOT / "tests" / "standins"

SCRIPT = r"""
from micropython import heap_lock, heap_unlock
from device import hand_config as hc
from device.hand.tactile import Tactile, _twins
from handfakes import FakeHAL


def make(cfg, fsr_max, fast):
    h = FakeHAL(fsr_max=fsr_max, log=4000)
    t = Tactile(h, cfg, 32000)
    if not fast:
        t._ftab = t._mtab = None
    return h, t


def state(t):
    return (list(t.raw), list(t.forces), list(t.mv), list(t.duty), bytes(t._on), bytes(t._kick))


FORCES = (-500, 149, 150, 199, 200, 201, 5999, 6000, 123456)
print("fast", _twins() is not None)
flat = hc.Config(FSR_CAL_COUNTS=(0, 300, 900, 1500, 2600, 4095), FSR_CAL_MN=(0, 100, 1000, 1000, 7000, 9000),
                 MOTOR_KICK_MS=200)
hc.check(flat)
cfgs = [(hc, 4095), (flat, 1023)]
def run(cfg, fmax):       # in a function: module-level names would grow the globals dict
    hv, tv = make(cfg, fmax, True)
    hp, tp = make(cfg, fmax, False)
    print("used", tv._ftab is not None and tv._mtab is not None, tp._ftab is None)
    pts = [v * fmax // cfg.FSR_CAL_FULL_SCALE for v in cfg.FSR_CAL_COUNTS]
    seed = 3
    same = 0
    raised = 0
    kicks = 0
    for rep in range(500):
        bad = rep % 37 == 5     # the error message allocates: this sense() runs unlocked
        for r in range(3):
            seed = (seed * 1103515245 + 12345) & 0x7FFFFFFF
            k = seed >> 16
            if rep % 7 == 0:
                v = pts[k % len(pts)] + (k >> 4) % 3 - 1     # at and beside a calibration point
            elif rep % 11 == 0:
                v = (0, fmax)[k & 1]
            else:
                v = k % (fmax + 1)
            if bad and r == 1 + rep % 2:
                v = fmax + 1 + k % 5            # a bad reading: raises after the regions before it
            hv.fsr[r] = hp.fsr[r] = max(0, v if bad else min(v, fmax))
        if not bad:
            heap_lock()
        try:
            e1 = e2 = None
            try:
                tv.sense()
            except ValueError as e:
                e1 = e
            try:
                tp.sense()
            except ValueError as e:
                e2 = e
            raised += e1 is not None
            same_err = (e1 is None) == (e2 is None) and (e1 is None or e1.args == e2.args)
            if bad:
                heap_lock()
            if rep % 13 == 4:
                for r in range(3):              # forces written straight in
                    f = FORCES[(rep // 13 + 4 * r) % 9]
                    tv.forces[r] = tp.forces[r] = f
            tv.drive()
            tp.drive()
        finally:
            heap_unlock()
        kicks += max(tp._kick) > 0
        same += same_err and state(tv) == state(tp)
    print("same", same, raised, kicks > 0, hv.nlog == hp.nlog and hv.log[:hv.nlog] == hp.log[:hp.nlog])


for cfg, fmax in cfgs:
    run(cfg, fmax)
"""


@pytest.mark.mcu
def test_viper_tactile_equals_python():
    lines = run_micropython(SCRIPT, extra_path=[STANDINS]).strip().splitlines()
    assert lines[0] == "fast True"
    for i in (1, 3):
        assert lines[i] == "used True True", lines
        cols = lines[i + 1].split()
        assert cols[0] == "same" and cols[1] == "500" and cols[4] == "True", lines
        assert int(cols[2]) >= 10          # bad readings were exercised
    assert lines[4].split()[3] == "True"    # the long kick ran over several windows
