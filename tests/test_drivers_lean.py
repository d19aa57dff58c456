"""The per-window driver paths (servo refresh, tactile sense/drive) give the
same integers as their one-value definitions (`Servos.pulse_of`, a plain
linear search of the FSR table, `Tactile.mv_of`) for every input."""


from device import hand_config as hc
from device.hand.servo import Servos
from device.hand.tactile import Tactile
from handfakes import FakeHAL


def _linear_force(t, counts):
    c, f = t.cal_c, t.cal_f
    if counts <= c[0]:
        return f[0]
    if counts >= c[len(c) - 1]:
        return f[len(c) - 1]
    j = 1
    while counts > c[j]:
        j += 1
    return f[j - 1] + (f[j] - f[j - 1]) * (counts - c[j - 1]) // (c[j] - c[j - 1])


def test_refresh_writes_pulse_of_every_angle():
    hal = FakeHAL()
    s = Servos(hal, hc, 32000)
    s.start(hc.SAFE_POSTURE_DD)
    for a in range(-50, 1900, 7):
        for i in range(3):
            s.pos[i] = a                # also outside the travel: clamped like pulse_of
        s.refresh()
        assert list(s.pulse) == [s.pulse_of(i, a) for i in range(3)]


def test_sense_matches_linear_search_for_every_reading():
    for fsr_max in (4095, 1023, 65535 // 16):
        hal = FakeHAL(fsr_max=fsr_max)
        t = Tactile(hal, hc, 32000)
        for v in range(fsr_max + 1):
            hal.fsr = [v, fsr_max - v, v // 2]
            t.sense()
            want = [_linear_force(t, x * t.full // fsr_max) for x in hal.fsr]
            assert list(t.forces) == want, v
            assert t.force_of(v * t.full // fsr_max) == want[0]


def test_drive_matches_mv_of_and_kicks():
    hal = FakeHAL()
    t = Tactile(hal, hc, 32000)
    f_hi = hc.FORCE_FEEDBACK_MAX_MN + 500
    for f in list(range(0, f_hi, 37)) + list(range(f_hi, -1, -41)):
        on = [t._on[r] for r in range(3)]
        kick = [t._kick[r] for r in range(3)]
        for r in range(3):
            t.forces[r] = f + 11 * r
        t.drive()
        for r in range(3):
            mv = t.mv_of(f + 11 * r, on[r])
            if mv and (kick[r] or not on[r]) and mv < t.mv_kick and (kick[r] > 0 or t.kick_windows > 0):
                mv = t.mv_kick
            assert t.mv[r] == mv, (f, r)
            assert t.duty[r] == mv * 65535 // hal.supply_mv
