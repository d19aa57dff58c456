"""hal_sim physics and signal models: EMG generator, subjects, scenario, servo,
hand/object, FSR, coin motor, clock, SimHAL ring writing, replay, recordings,
metrics. No device application here (see test_hal_sim_e2e.py)."""

import numpy as np
import pytest

from device import config, hand_config
from device.ringbuf import RingBuffer
from hal_sim import clock, emg, fsr, metrics, motor, servo
from hal_sim.emg import SimEMG
from hal_sim.hal import SimHAL
from hal_sim.hand import GraspObject, Hand
from hal_sim.scenario import Scenario
from hal_sim.subjects import Subject
from hal_sim.world import World

FS = config.FS_HZ
NAMES = config.CLASS_NAMES


def _steps(hold=2.0, rest=1.0, reps=1):
    out = []
    for _ in range(reps):
        for g in NAMES[1:]:
            out += [("rest", rest), (g, hold)]
    return out + [("rest", rest)]


def _segments(sc, x, skip_s=0.4):
    """{class: [segment arrays]} with the first skip_s of each step dropped."""
    out = {}
    skip = int(skip_s * FS)
    for (name, _), s, e in zip(sc.steps, sc.starts, sc.ends):
        out.setdefault(name, []).append(x[s + skip:e].astype(float))
    return out


@pytest.fixture(scope="module")
def subject():
    """The generator's mechanics (modulation, ramps, spectra, mains, crosstalk,
    block independence) on the pre-calibration subject, whose clean signal
    the thresholds below were set for; the calibrated subjects are tested in
    test_hal_sim_realism.py."""
    return Subject.legacy(1)


@pytest.fixture(scope="module")
def session(subject):
    sc = Scenario(_steps(reps=3), fs=FS)
    src = SimEMG(subject, sc, seed=5, fs=FS)
    return sc, src.read(sc.samples)


def _psd(x):
    """Averaged periodogram (Hann, 512-sample segments, 50 % overlap) of a 1-D signal."""
    n = 512
    w = np.hanning(n)
    segs = [x[i:i + n] - x[i:i + n].mean() for i in range(0, len(x) - n, n // 2)]
    p = np.mean([np.abs(np.fft.rfft(s * w)) ** 2 for s in segs], axis=0)
    return np.fft.rfftfreq(n, 1.0 / FS), p


# --- EMG ---

def test_adc_range_and_mid_rail_bias(session):
    sc, x = session
    assert x.dtype.kind == "i" and x.shape == (sc.samples, 3)
    assert x.min() >= emg.ADC_MIN and x.max() <= emg.ADC_MAX
    rest = np.concatenate(_segments(sc, x)["rest"])
    # mid-rail bias plus a small residual offset (+/-40 uV = +/-50 counts)
    assert np.all(np.abs(rest.mean(axis=0) - emg.ADC_MID) < 60)
    # a strong contraction stays far from the rails (no routine clipping)
    assert np.mean((x == emg.ADC_MIN) | (x == emg.ADC_MAX)) < 1e-3


def test_spectrum_band_limited_with_peak_50_150_hz(session):
    sc, x = session
    seg = _segments(sc, x)
    for name in NAMES[1:]:
        a = seg[name][0]
        ch = int(np.argmax(a.std(axis=0)))
        f, p = _psd(a[:, ch])
        ps = np.convolve(p, np.ones(5) / 5, mode="same")       # ~20 Hz smoothing
        peak = f[np.argmax(ps)]
        assert 50 <= peak <= 150, (name, peak)
        band = (f >= 20) & (f <= 450)
        assert p[band].sum() / p.sum() > 0.9, name
        assert p[f > 600].sum() / p.sum() < 0.01, name


def test_mains_interference_at_50_hz(subject):
    x = SimEMG(subject, Scenario([("rest", 4.0)], fs=FS), seed=1).read(4 * FS).astype(float)
    f = np.fft.rfftfreq(len(x), 1.0 / FS)
    for c in range(x.shape[1]):
        spec = np.abs(np.fft.rfft((x[:, c] - x[:, c].mean()) * np.hanning(len(x))))
        at = spec[np.abs(f - 50) < 0.5].max()
        around = np.median(spec[(np.abs(f - 50) > 3) & (np.abs(f - 50) < 15)])
        assert at > 5 * around, c


def test_activation_modulates_amplitude_and_gestures_differ(session, subject):
    sc, x = session
    seg = _segments(sc, x)
    rest = np.mean([s.std(axis=0) for s in seg["rest"]], axis=0)
    pats = {}
    for name in NAMES[1:]:
        rms = np.mean([s.std(axis=0) for s in seg[name]], axis=0)
        assert rms.max() > 8 * rest.max(), name          # contraction far above rest
        pats[name] = np.log(rms) - np.log(rms).mean()
    names = NAMES[1:]
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            assert np.linalg.norm(pats[names[i]] - pats[names[j]]) > 0.3, (names[i], names[j])


def test_windows_separable_across_sessions(subject):
    """Nearest-centroid on log window RMS: fitted on one session seed,
    scored on another; real variability but separable."""
    def feats(seed):
        sc = Scenario(_steps(reps=2), fs=FS)
        x = SimEMG(subject, sc, seed=seed, fs=FS).read(sc.samples).astype(float)
        F, Y = [], []
        for s, e, g in zip(sc.starts, sc.ends, sc.indices):
            for w in range(s + 800, e - 128, 64):
                F.append(np.log(x[w:w + 128].std(axis=0)))
                Y.append(g)
        return np.array(F), np.array(Y)
    Fa, Ya = feats(11)
    Fb, Yb = feats(12)
    cent = np.array([Fa[Ya == g].mean(axis=0) for g in range(len(NAMES))])
    pred = np.argmin(((Fb[:, None, :] - cent[None]) ** 2).sum(axis=2), axis=1)
    acc = np.mean(pred == Yb)
    assert acc > 0.9, acc
    assert acc < 1.0 or np.std(Fb[Yb == 2], axis=0).max() > 0.05   # not noise-free


def test_effort_varies_between_repetitions(subject):
    sc = Scenario([("rest", 0.5), ("grasp", 1.0)] * 10, fs=FS)
    x = SimEMG(subject, sc, seed=8, fs=FS).read(sc.samples).astype(float)
    rms = np.array([x[s + 800:e, 0].std() for s, e, g in zip(sc.starts, sc.ends, sc.indices) if g])
    assert len(rms) == 10
    assert rms.std() / rms.mean() > 0.08, rms          # effort 0.6-1.4 per repetition
    assert rms.max() / rms.min() > 1.3, rms


def test_crosstalk_correlates_channels(session):
    sc, x = session
    a = _segments(sc, x)["grasp"][0]
    c = np.corrcoef(a.T)
    assert max(c[0, 1], c[0, 2], c[1, 2]) > 0.05


def test_onset_ramp(subject):
    sc = Scenario([("rest", 1.0), ("grasp", 1.0)], fs=FS)
    x = SimEMG(subject, sc, seed=2, fs=FS).read(sc.samples).astype(float)
    on = sc.starts[1]
    early = x[on:on + 20, 0].std()                  # first 10 ms
    late = x[on + 800:on + 1600, 0].std()           # 0.4-0.8 s after onset
    before = x[on - 400:on, 0].std()
    assert early < 0.5 * late and late > 5 * before


def test_samples_do_not_depend_on_block_size(subject):
    sc = Scenario(_steps(hold=1.0, rest=0.5), fs=FS)
    ref = SimEMG(subject, sc, seed=3)
    full = np.concatenate([ref.read(16) for _ in range(sc.samples // 16)])
    rng = np.random.default_rng(0)
    other = SimEMG(subject, sc, seed=3)
    parts, n = [], 0
    while n < len(full):
        k = int(min(rng.integers(1, 5000), len(full) - n))
        parts.append(other.read(k))
        n += k
    assert np.array_equal(np.concatenate(parts), full)
    assert ref.transitions == other.transitions
    assert len(ref.transitions) == len(sc.steps)


def test_seeds_and_subjects():
    s1, s1b, s2 = Subject.from_seed(1), Subject.from_seed(1), Subject.from_seed(2)
    assert np.array_equal(s1.patterns, s1b.patterns)
    assert not np.allclose(s1.patterns, s2.patterns)
    sc = Scenario([("rest", 0.5), ("open", 0.5)], fs=FS)
    a = SimEMG(s1, sc, seed=1).read(2000)
    assert np.array_equal(a, SimEMG(s1, sc, seed=1).read(2000))
    assert not np.array_equal(a, SimEMG(s1, sc, seed=2).read(2000))
    with pytest.raises(ValueError, match="subject seed"):
        Subject.from_seed(-1)


def test_set_gesture_overrides_and_returns(subject):
    sc = Scenario([("rest", 5.0)], fs=FS)
    src = SimEMG(subject, sc, seed=1)
    before = src.read(1000).astype(float)[:, 0].std()
    src.set_gesture("grasp")
    x = src.read(2000).astype(float)
    assert src.gesture == NAMES.index("grasp")
    assert x[1000:, 0].std() > 5 * before
    src.set_gesture(None)
    assert src.gesture == config.REST
    assert [g for _, g in src.transitions] == [0, NAMES.index("grasp"), 0]
    assert src.transitions[1][0] == 1000 and src.transitions[2][0] == 3000
    with pytest.raises(ValueError, match="unknown gesture"):
        src.set_gesture("wave")


# --- scenario ---

def test_scenario_parse_fit_and_truth():
    sc = Scenario.parse("rest:1, grasp:0.5 rest:0.5", fs=FS)
    assert sc.samples == 4000
    assert sc.gesture_at(1999) == 0 and sc.gesture_at(2000) == NAMES.index("grasp")
    assert sc.onsets() == [(2000, NAMES.index("grasp")), (3000, config.REST)]
    long = sc.fitted(5.0)
    assert long.samples == 10000 and long.gesture_at(6500) == NAMES.index("grasp")
    assert sc.fitted(1.2).samples == 2400
    with pytest.raises(ValueError, match="jump"):
        Scenario.parse("jump:1")
    with pytest.raises(ValueError, match="seconds"):
        Scenario([("rest", 0)])


# --- servo ---

def _servo(**kw):
    return servo.Servo("test", 500, 2500, 0, 180, angle=kw.pop("angle", 0.0), **kw)


def test_servo_pulse_to_angle_and_speed_limit():
    s = _servo()
    s.set_pulse(2500)
    t = 0
    reached = None
    while t < 1000000:
        s.advance(t, t + 1000)
        t += 1000
        if reached is None and s.angle >= 180 - 1e-9:
            reached = t
    assert s.angle == pytest.approx(180)
    # 180 deg at 0.15 s / 60 deg = 0.45 s, after the first 20 ms frame
    assert 0.45e6 <= reached - servo.PERIOD_US <= 0.46e6
    s.set_pulse(1500)
    s.advance(t, t + 1000000)
    assert s.angle == pytest.approx(90)


def test_servo_latches_at_frames_and_has_a_dead_band():
    s = _servo(angle=90.0)
    s.set_pulse(1500)
    s.advance(0, 100000)
    assert s.angle == pytest.approx(90)
    s.set_pulse(1502)                      # 2 us < dead band
    s.advance(100000, 200000)
    assert s.angle == pytest.approx(90)
    s.set_pulse(1520)                      # 1.8 deg
    s.advance(200000, 200000 + 5000)        # before the next frame: nothing yet
    assert s.angle == pytest.approx(90)
    s.advance(205000, 300000)
    assert s.angle == pytest.approx(91.8)


def test_servo_goes_limp_without_pulses():
    s = _servo(angle=90.0)
    s.set_pulse(1500)
    s.advance(0, 100000)
    assert not s.limp
    s.set_pulse(0)
    s.advance(100000, 130000)               # one missing frame: still holding
    assert not s.limp
    s.advance(130000, 200000)
    assert s.limp and s.target is None


def test_servo_limit_violations_counted():
    s = _servo()
    s.set_pulse(1500)
    s.advance(0, 100000)
    assert s.violations == 0
    s.set_pulse(2700)
    s.advance(100000, 200000)
    assert s.violations == 1 and s.angle <= 180
    narrow = servo.Servo("w", 500, 2500, 10, 170, angle=90)
    narrow.set_pulse(2450)                 # 175.5 deg: beyond the 170 deg stop
    narrow.advance(0, 1000000)
    assert narrow.violations == 1 and narrow.angle == pytest.approx(170)


# --- hand and object ---

def _hand_run(hand, pulses, t0, dur_us):
    for i, p in enumerate(pulses):
        hand.servos[i].set_pulse(p)
    hand.advance(t0, t0 + dur_us)
    return t0 + dur_us


def test_object_stops_fingers_and_force_rises_with_closing():
    cfg = hand_config
    hand = Hand(obj=GraspObject(closure=0.5, thumb_closure=0.5))
    contact = hand.contact_deg(1)
    pulse_of = lambda i, deg: cfg.SERVO_PULSE_0_US[i] + (cfg.SERVO_PULSE_180_US[i] - cfg.SERVO_PULSE_0_US[i]) * deg / 180
    t = 0
    forces = []
    for extra in (-5, 2, 6, 12, 40):
        a = contact + extra
        t = _hand_run(hand, [pulse_of(0, hand.contact_deg(0) + extra), pulse_of(1, a), 1500], t, 600000)
        forces.append(hand.forces[1])
        assert hand.servos[1].angle < max(a, contact) + 1e-6
    assert forces[0] == 0
    assert all(b > a for a, b in zip(forces, forces[1:]))
    # the drive saturates: force bounded by the servo's stall force
    assert sum(hand.forces[1:]) <= 16.0 + 1e-6
    assert hand.holding
    # servos stop -> limp -> the squeezed object pushes the fingers back, force drops
    t = _hand_run(hand, [0, 0, 0], t, 500000)
    assert hand.forces[1] < 0.05 * forces[-1]


def test_no_object_closes_fully():
    hand = Hand(obj=None)
    cfg = hand_config
    _hand_run(hand, [cfg.SERVO_PULSE_0_US[i] + (cfg.SERVO_PULSE_180_US[i] - cfg.SERVO_PULSE_0_US[i])
                         * cfg.CLOSED_DD[i] / 1800 for i in range(2)] + [1500], 0, 1000000)
    assert hand.closure(1) == pytest.approx(1.0, abs=0.01)
    assert max(hand.forces) == 0


# --- FSR ---

def test_fsr_divider_follows_the_power_law():
    assert fsr.resistance(1.0) == pytest.approx(6000)
    assert fsr.resistance(10.0) == pytest.approx(6000 * 10 ** -0.78)
    assert fsr.read(0.0) <= 6                       # open film
    readings = [fsr.read(f) for f in (0.2, 0.5, 1, 2, 5, 10)]
    assert all(b > a for a, b in zip(readings, readings[1:]))
    assert abs(fsr.read(1.0, 7, 0) - 4095 * 10 / 16) <= 2
    for f in (0.3, 1.0, 4.0, 9.0):
        assert fsr.force_of_counts(fsr.counts_of(f)) == pytest.approx(f, rel=1e-6)
    assert {fsr.read(1.0, t, 1) for t in range(50)} <= {2558, 2559, 2560}


# --- coin motor ---

def _spin(m, volts, seconds, dt=0.001):
    m.set_duty(int(round(volts / motor.SUPPLY_V * 65535)))
    for _ in range(int(round(seconds / dt))):
        m.advance(dt)
    return m.speed


def test_coin_motor_start_voltage_and_spin_up():
    m = motor.CoinMotor()
    assert _spin(m, 1.8, 0.5) == 0.0                # below the start voltage: stalled
    assert _spin(m, 2.5, 0.030) == pytest.approx(1 - np.exp(-1), rel=0.05)   # tau 30 ms
    assert _spin(m, 2.5, 0.2) == pytest.approx(1.0, rel=0.01)
    assert _spin(m, 1.6, 0.3) > 0.1                  # once turning it keeps turning
    assert _spin(m, 0.0, 0.5) == 0.0
    assert m.overvolt_s == 0
    _spin(m, 3.3, 0.1)
    assert m.overvolt_s == pytest.approx(0.1, abs=0.002)
    with pytest.raises(ValueError, match="duty"):
        m.set_duty(70000)


# --- clock and SimHAL ---

def test_clock():
    assert clock.us_of(2001, 2000) == 1000500
    assert clock.ticks_us((1 << 30) + 5) == 5


def test_dma_writes_the_ring_like_push_frame():
    """The DMA path leaves exactly the ring push_frame would, across wraps."""
    rng = np.random.default_rng(1)
    ring_a = RingBuffer(3, 128, 64)
    ring_b = RingBuffer(3, 128, 64)
    wa, wb = World(seed=1, obj=None), World(seed=1, obj=None)
    hal = SimHAL(wa, push="dma")
    hal.start_emg(ring_a)
    starts_a, starts_b = [], []
    for _ in range(80):
        hal.block = int(rng.integers(1, 65))
        hal.poll()
        for f in wb.advance(hal.block).tolist():
            ring_b.push_frame(f)
        assert ring_a.buf == ring_b.buf
        assert (ring_a.written, ring_a.slot()) == (ring_b.written, ring_b.slot())
        starts_a.append(ring_a.next_window())
        starts_b.append(ring_b.next_window())
    assert starts_a == starts_b and max(starts_a) >= 0
    assert wa.t > 2 * ring_a.capacity                 # the ring wrapped
    bad = SimHAL(World(seed=1), push="dma")
    bad.start_emg(RingBuffer(3, 128, 64, adc_min=0, adc_max=1000))
    with pytest.raises(ValueError, match="outside 0..1000"):
        bad.poll()


def test_world_actuator_inputs_are_checked():
    w = World(seed=1)
    with pytest.raises(ValueError, match="servo index"):
        w.set_servo_pulse(3, 1500)
    with pytest.raises(ValueError, match="FSR region"):
        w.fsr_counts(5)
    with pytest.raises(ValueError, match="duty"):
        w.set_motor_duty(0, -1)


# --- metrics ---

def test_metrics_accuracy_and_onset_delay():
    fs = 1000
    t = np.arange(0, 3000, 32)
    truth = np.where(t >= 1000, 2, 0)
    decision = np.where(t >= 1100, 2, 0)
    tr = [(0, 0), (1000, 2)]
    acc, acc_all, n_ok, n_all = metrics.accuracy(t, truth, decision, tr, fs)
    assert acc == 1.0 and acc_all < 1.0 and n_ok < n_all
    d = metrics.onset_delays(t, decision, tr, fs)
    assert d == [(1000, 2, pytest.approx(1120 - 1000))]
    assert metrics.onset_delays(t, np.zeros_like(t), tr, fs)[0][2] is None
