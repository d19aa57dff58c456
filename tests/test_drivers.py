"""Servo and tactile drivers and the hand configuration (device/hand/servo.py, tactile.py, hand_config.py)."""

from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

from device import hand_config as hc
from device.hand.servo import Servos
from device.hand.tactile import Tactile
from handfakes import FakeHAL
from mpy import run_micropython

HOP_US = 32000


# --- servo ------------------------------------------------------------------

def test_pulse_end_points_and_linear_map():
    cfg = hc.Config(SERVO_MIN_DD=(0, 0, 0), SERVO_MAX_DD=(1800, 1800, 1800))
    s = Servos(FakeHAL(), cfg, HOP_US)
    for i in range(3):
        assert s.pulse_of(i, 0) == cfg.SERVO_PULSE_0_US[i]
        assert s.pulse_of(i, 1800) == cfg.SERVO_PULSE_180_US[i]
        mid = (cfg.SERVO_PULSE_0_US[i] + cfg.SERVO_PULSE_180_US[i] + 1) // 2
        assert abs(s.pulse_of(i, 900) - mid) <= 1


def test_mirrored_servo_and_clamping():
    cfg = hc.Config(SERVO_PULSE_0_US=(2400, 600, 550), SERVO_PULSE_180_US=(600, 2400, 2450))
    s = Servos(FakeHAL(), cfg, HOP_US)
    assert s.pulse_of(0, cfg.SERVO_MIN_DD[0]) > s.pulse_of(0, cfg.SERVO_MAX_DD[0])
    # beyond the travel: clamped to the travel's pulse
    assert s.pulse_of(0, -5000) == s.pulse_of(0, cfg.SERVO_MIN_DD[0])
    assert s.pulse_of(1, 99999) == s.pulse_of(1, cfg.SERVO_MAX_DD[1])


def test_start_goes_straight_to_safe_posture_and_refreshes():
    hal = FakeHAL()
    s = Servos(hal, hc, HOP_US)
    with pytest.raises(RuntimeError, match="before start"):
        s.refresh()
    s.start(hc.SAFE_POSTURE_DD)
    assert list(s.pos) == list(hc.SAFE_POSTURE_DD)
    assert list(s.pulse) == [s.pulse_of(i, hc.SAFE_POSTURE_DD[i]) for i in range(3)]
    assert hal.pulse_writes == 0        # the driver computes; device.hand.motion writes
    for _ in range(5):
        s.update()                      # nothing to do: the pulses stay computed
    assert list(s.pulse) == [s.pulse_of(i, hc.SAFE_POSTURE_DD[i]) for i in range(3)]
    with pytest.raises(ValueError, match="servo 2 angle 1900"):
        s.start((600, 600, 1900))


def test_slew_limit():
    hal = FakeHAL()
    s = Servos(hal, hc, HOP_US)
    s.start(hc.SAFE_POSTURE_DD)
    s.set_target(2, 1800)
    s.update()
    step = (hc.SERVO_SLEW_DDPS[2] * HOP_US + 500000) // 1000000
    assert s.pos[2] == hc.SAFE_POSTURE_DD[2] + step
    s.set_target(0, -100)               # clamped to the travel
    assert s.target[0] == hc.SERVO_MIN_DD[0]


def test_release_stops_pulses():
    hal = FakeHAL()
    s = Servos(hal, hc, HOP_US)
    s.start(hc.SAFE_POSTURE_DD)
    s.release()
    assert list(s.pulse) == [0, 0, 0] and not s.started


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 2), st.integers(-100000, 100000)), max_size=80))
def test_pulse_never_leaves_calibrated_range(moves):
    hal = FakeHAL()
    s = Servos(hal, hc, HOP_US)
    s.start(hc.SAFE_POSTURE_DD)
    for i, a in moves:
        s.set_target(i, a)
        s.update()
        for j in range(3):
            hal.servo_pulse_us(j, s.pulse[j])     # what device.hand.motion writes
    for i in range(3):
        lo = min(hc.SERVO_PULSE_0_US[i], hc.SERVO_PULSE_180_US[i])
        hi = max(hc.SERVO_PULSE_0_US[i], hc.SERVO_PULSE_180_US[i])
        assert hal.pulse_writes == 3 * len(moves)
        assert lo <= hal.pulse_min[i] and hal.pulse_max[i] <= hi
        assert s.pulse_of(i, hc.SERVO_MIN_DD[i]) <= hal.pulse_min[i]
        assert hal.pulse_max[i] <= s.pulse_of(i, hc.SERVO_MAX_DD[i])


# --- tactile ----------------------------------------------------------------

def make_tactile(cfg=hc, supply=3300):
    hal = FakeHAL()
    hal.supply_mv = supply
    return Tactile(hal, cfg, HOP_US), hal


def test_force_table_interpolates_and_clamps():
    t, _ = make_tactile()
    c, f = hc.FSR_CAL_COUNTS, hc.FSR_CAL_MN
    for i in range(len(c)):
        assert t.force_of(c[i]) == f[i]
    for i in range(len(c) - 1):
        m = (c[i] + c[i + 1]) // 2
        want = f[i] + (f[i + 1] - f[i]) * (m - c[i]) // (c[i + 1] - c[i])
        assert t.force_of(m) == want
    assert t.force_of(-5) == f[0] and t.force_of(99999) == f[-1]
    prev = -1
    for v in range(0, 4096, 7):
        assert t.force_of(v) >= prev
        prev = t.force_of(v)


def test_fsr_scale_of_the_hal():
    t, hal = make_tactile()
    hal.fsr_max = 1023
    t2 = Tactile(hal, hc, HOP_US)
    hal.fsr[0] = 1023
    t2.sense()
    assert t2.forces[0] == hc.FSR_CAL_MN[-1]


def counts_for(t, force):
    """Smallest 12-bit reading giving at least `force` mN."""
    for v in range(4096):
        if t.force_of(v) >= force:
            return v
    raise AssertionError


def test_no_contact_no_vibration_and_voltage_range():
    t, hal = make_tactile()
    seen = set()
    sweep = list(range(0, 4096, 5))
    for k, v in enumerate(sweep + sweep[::-1]):
        hal.fsr[0] = v
        t.sense()
        t.drive()
        mv = t.duty[0] * hal.supply_mv // 65535
        rising = k < len(sweep)
        if t.forces[0] < (hc.FORCE_CONTACT_MN if rising else hc.FORCE_RELEASE_MN):
            assert t.duty[0] == 0
        else:
            assert hc.MOTOR_MIN_MV - 2 <= mv <= 2500    # in the range that vibrates, <= 2.5 V
        seen.add(t.duty[0])
    assert max(seen) == 2500 * 65535 // 3300              # saturates at 2.5 V


def test_saturates_above_feedback_max_and_kick():
    t, hal = make_tactile()
    kick_windows = -(-hc.MOTOR_KICK_MS * 1000 // HOP_US)
    hal.fsr[1] = counts_for(t, hc.FORCE_CONTACT_MN)
    duties = []
    for _ in range(kick_windows + 3):
        t.sense()
        t.drive()
        duties.append(t.duty[1])
    kick = hc.MOTOR_KICK_MV * 65535 // 3300
    assert duties[:kick_windows] == [kick] * kick_windows
    assert duties[kick_windows] == hc.MOTOR_MIN_MV * 65535 // 3300
    hal.fsr[1] = 4095
    t.sense()
    t.drive()
    assert t.mv[1] == hc.MOTOR_MAX_MV
    hal.fsr[1] = 0
    t.sense()
    t.drive()
    assert t.duty[1] == 0 and list(hal.duty) == [0, 0, 0]


def test_contact_hysteresis():
    t, hal = make_tactile()
    on = counts_for(t, hc.FORCE_CONTACT_MN)
    between = counts_for(t, hc.FORCE_RELEASE_MN)
    assert t.force_of(between) < hc.FORCE_CONTACT_MN
    hal.fsr[2] = between
    t.sense()
    t.drive()
    assert t.duty[2] == 0                # not yet in contact
    hal.fsr[2] = on
    t.sense()
    t.drive()
    hal.fsr[2] = between
    t.sense()
    t.drive()
    assert t.mv[2] == hc.MOTOR_MIN_MV    # stays on until below the release force


def test_duty_relative_to_supply():
    t, hal = make_tactile(supply=5000)
    hal.fsr[0] = 4095
    t.sense()
    t.drive()
    assert t.duty[0] == 2500 * 65535 // 5000


def test_bad_reading_and_supply_errors():
    t, hal = make_tactile()
    hal.fsr[1] = 5000
    with pytest.raises(ValueError, match="FSR region 1: reading 5000"):
        t.sense()
    with pytest.raises(ValueError, match="supply_mv 1800"):
        make_tactile(supply=1800)


def test_off_clears_and_rekicks():
    t, hal = make_tactile()
    hal.fsr[0] = 4095
    t.sense()
    t.drive()
    t.drive()
    t.off()
    assert list(hal.duty) == [0, 0, 0]
    t.drive()
    assert t.mv[0] == max(hc.MOTOR_KICK_MV, hc.MOTOR_MAX_MV)


# --- configuration ----------------------------------------------------------

def test_default_config_is_valid():
    assert hc.check(hc) is hc
    assert hc.MOTOR_MAX_MV <= 2500 and hc.MOTOR_MIN_MV >= 1500


@pytest.mark.parametrize("field,value,word", [
    ("SERVO_PULSE_0_US", (400, 600, 550), "outside 500..2500"),
    ("SERVO_PULSE_180_US", (2400, 2600, 2450), "outside 500..2500"),
    ("SERVO_PULSE_180_US", (600, 2400, 2450), "end-points are equal"),
    ("SAFE_POSTURE_DD", (600, 600, 1900), "wrist outside"),
    ("OPEN_DD", (0, 100), "thumb angle outside"),
    ("FSR_CAL_COUNTS", (0, 5, 5) + hc.FSR_CAL_COUNTS[3:], "rise strictly"),
    ("FSR_CAL_MN", hc.FSR_CAL_MN[:3] + (100,) + hc.FSR_CAL_MN[4:], "must not fall"),
    ("FSR_CAL_MN", hc.FSR_CAL_MN[:-1], "tuple of 20 values"),
    ("GRIP_FORCE_LIMIT_MN", 99999, "GRIP_FORCE_LIMIT_MN"),
    ("ONSET_K", 9, "ONSET_K"),
    ("CLOSE_SPEED_DDPS", 5000, "slew ceiling"),
    ("CLASS_ACTIONS", {"rest": 9}, "ACTION_STOP"),
])
def test_bad_config_names_the_field(field, value, word):
    with pytest.raises(ValueError, match=word):
        hc.check(hc.Config(**{field: value}))


def test_unknown_override():
    with pytest.raises(ValueError, match="unknown field GRIP_FORCE"):
        hc.Config(GRIP_FORCE=1)


# --- the same drivers under the real MicroPython ----------------------------

DRIVER_SCRIPT = r"""
from device import hand_config as hc
from device.hand.servo import Servos
from device.hand.tactile import Tactile
from handfakes import FakeHAL
hal = FakeHAL()
s = Servos(hal, hc, 32000)
s.start(hc.SAFE_POSTURE_DD)
t = Tactile(hal, hc, 32000)
out = []
for k in range(40):
    s.set_target(k % 3, (k * 977) % 2200 - 200)
    s.update()
    hal.fsr[k % 3] = (k * 331) % 4096
    t.sense()
    t.drive()
    out.append((list(s.pos), list(s.pulse), list(t.forces), list(t.duty)))
print(out)
"""


@pytest.mark.mcu
def test_drivers_identical_under_micropython():
    standins = Path(__file__).resolve().parent / "standins"
    got = run_micropython(DRIVER_SCRIPT, extra_path=[standins]).strip()
    import contextlib
    import io
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        exec(DRIVER_SCRIPT, {})
    assert got == buf.getvalue().strip()


def test_calibration_that_would_overflow_32_bits_is_refused():
    cfg = hc.Config(FSR_CAL_FULL_SCALE=65535, FSR_CAL_COUNTS=(0, 65535), FSR_CAL_MN=(0, 100000))
    with pytest.raises(ValueError, match="too steep for 32-bit"):
        hc.check(cfg)
    ok = hc.Config(FSR_CAL_FULL_SCALE=65535, FSR_CAL_COUNTS=(0, 30000, 65535), FSR_CAL_MN=(0, 20000, 30000))
    hc.check(ok)
    hal = FakeHAL()
    hal.fsr_max = 65535
    with pytest.raises(ValueError, match="would pass 2\\*\\*30"):
        Tactile(hal, ok, HOP_US)
