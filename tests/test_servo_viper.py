"""The viper twin of `Servos.update` (`device/hand/servo_viper.py`, the default on
MicroPython ports with viper) gives the same positions, pulses and HAL writes
as the pure-Python update, heap locked, on every MicroPython target: targets
far and near, angles outside the travel and negative, every servo's slew."""

import pytest

from mpy import ROOT, run_micropython

STANDINS = ROOT / "tests" / "standins"

SCRIPT = r"""
from micropython import heap_lock, heap_unlock
from device import hand_config as hc
from device.hand.servo import Servos, _slew_pulses
from handfakes import FakeHAL


def make(fast):
    h = FakeHAL(log=8000)
    s = Servos(h, hc, 32000)
    if not fast:
        s._fast = None
    s.start(hc.SAFE_POSTURE_DD)
    h.nlog = 0
    return h, s


print("fast", _slew_pulses is not None)
hv, sv = make(True)
hp, sp = make(False)
print("used", sv._fast is not None, sp._fast is None)
seed = 5
same = 0
lo = hi = 0
for rep in range(600):
    for i in range(3):
        seed = (seed * 1103515245 + 12345) & 0x7FFFFFFF
        a = (seed >> 8) % 2200 - 200            # -200..1999: outside the travel too
        if rep % 50 == 7:
            sv.pos[i] = sp.pos[i] = a           # an angle written straight into pos
        if rep % 3:
            sv.set_target(i, a)
            sp.set_target(i, a)
        else:
            sv.target[i] = sp.target[i] = a     # unclamped target
    heap_lock()
    try:
        sv.update()
        sp.update()
    finally:
        heap_unlock()
    same += sv.pos == sp.pos and sv.pulse == sp.pulse
    lo = min(lo, min(sp.pos))
    hi = max(hi, max(sp.pos))
print("same", same, hv.nlog == hp.nlog and hv.log == hp.log, lo, hi)
"""


@pytest.mark.mcu
def test_viper_servo_update_equals_python():
    lines = run_micropython(SCRIPT, extra_path=[STANDINS]).strip().splitlines()
    assert lines[0] == "fast True"
    assert lines[1] == "used True True"
    cols = lines[2].split()
    assert cols[:3] == ["same", "600", "True"], lines
    assert int(cols[3]) < 0 < int(cols[4])      # negative angles were exercised
