"""The simulated world: a subject making gestures, the hand, its sensors and motors.

`World` advances everything in steps of whole EMG samples:
`advance(n)` returns the next n samples of EMG ADC counts (int32 [n, C]) and
runs the hand (servo physics, object contact), the FSR forces and the coin
motors over the same n / fs seconds, with the actuator commands last given.
Commands given between two `advance` calls take effect from that instant.

EMG source: `SimEMG` (simulated subject following `scenario`, or a gesture
set with `set_gesture`) or a replayed recording (`hal_sim.replay`).
`subject` is a Subject, a seed or a name ("easy", see `subjects.named`);
`changes` (a `hal_sim.changes.Changes`) applies the everyday changes;
`prompted`: the script's changes are prompts the subject reacts to (after
the subject's reaction time), as when a user follows `python -m hal_sim`;
`gain`: the simulated board's front-end gain (V/V, one of
`hal_sim.emg.GAIN_STEPS`), as set at fitting; default `shipped_gain()`, the
gain the shipped weights were trained at (the board of the default user, who
was fitted and trained; 1000, the paper's, for weights without GAIN).
"""

import numpy as np

from device import config
from hal_sim import clock, fsr
from hal_sim.emg import GAIN, GAIN_STEPS, SimEMG
from hal_sim.hand import GraspObject, Hand
from hal_sim.motor import CoinMotor
from hal_sim.scenario import Scenario
from hal_sim.subjects import DEFAULT_SUBJECT, named

DEFAULT_OBJECT = "default"        # sentinel: World(obj=...) default is GraspObject()


def shipped_gain():
    """GAIN of the shipped weights (device/trained/weights.py) if it is a board step, else GAIN (1000)."""
    import device.trained.weights as shipped
    from device.model import load_gain
    g = load_gain(shipped, "device.trained.weights")
    return g if g in GAIN_STEPS else GAIN


class World:
    """Subject + hand + sensors on one clock (sample index `t`, `t_us`)."""

    def __init__(self, seed=1, scenario=None, fs=config.FS_HZ, subject=None, obj=DEFAULT_OBJECT,
                 hand_cfg=None, emg=None, record_emg=False, changes=None, prompted=False, gain=None):
        self.seed = int(seed)
        self.changes = changes
        if emg is None:
            subject = named(DEFAULT_SUBJECT if subject is None else subject)
            if changes is not None:
                subject = changes.apply(subject)
            if scenario is None:
                scenario = Scenario(fs=fs)
            elif scenario.fs != fs:
                raise ValueError("scenario is at %d Hz but the world runs at %d Hz" % (scenario.fs, fs))
            emg = SimEMG(subject, scenario, seed=self.seed, fs=fs, prompted=prompted,
                         gain=shipped_gain() if gain is None else gain)
        self.emg = emg
        self.subject = getattr(emg, "subject", None)
        self.scenario = getattr(emg, "scenario", None)
        self.fs = int(emg.fs)
        self.channels = emg.channels
        self.adc_min = emg.adc_min
        self.adc_max = emg.adc_max
        self.gain = getattr(emg, "gain", None)     # V/V; a replay's own recording gain, or None
        if obj is DEFAULT_OBJECT:
            obj = GraspObject()
        kw = {} if hand_cfg is None else {"cfg": hand_cfg}
        self.hand = Hand(obj=obj, **kw)
        self.motors = [CoinMotor(n) for n in self.hand.cfg.REGION_NAMES]
        self.t = 0
        from hal_sim.invariants import SlewChecker
        # every servo pulse the device commands passes this check (hal_sim.invariants)
        self.slew = SlewChecker(self.hand.cfg, self.fs)
        self.schedule = []          # [(sample, gesture name or None)] still to come, in order
        self.record_emg = record_emg
        self.emg_blocks = []

    # --- time ---
    @property
    def t_us(self):
        return clock.us_of(self.t, self.fs)

    @property
    def seconds(self):
        return self.t / self.fs

    def advance(self, n):
        """Next `n` EMG samples (int32 [n, C] counts); the hand and motors run
        for the same time."""
        x = self._read(n) if self.schedule else self.emg.read(n)
        t0 = self.t_us
        self.t += n
        t1 = self.t_us
        self.hand.advance(t0, t1)
        dt = (t1 - t0) * 1e-6
        for m in self.motors:
            m.advance(dt)
        if self.record_emg:
            self.emg_blocks.append(x)
        return x

    def _read(self, n):
        """emg.read(n), applying the scheduled gesture changes at their sample."""
        parts = []
        t, end = self.t, self.t + n
        while self.schedule and self.schedule[0][0] < end:
            at, name = self.schedule.pop(0)
            if at > t:
                parts.append(self.emg.read(at - t))
                t = at
            self.emg.set_gesture(name)
        parts.append(self.emg.read(end - t))
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    # --- the user ---
    def schedule_gesture(self, sample, name):
        """Make gesture `name` from sample `sample` on (None: the scenario); a
        sample already past takes effect now. Changes apply in sample order."""
        self.schedule.append((max(int(sample), self.t), name))
        self.schedule.sort(key=lambda e: e[0])

    def set_gesture(self, name):
        """Make gesture `name` from now on (None: follow the scenario again)."""
        self.emg.set_gesture(name)

    @property
    def gesture(self):
        """Class index of the gesture being made now (the ground truth)."""
        return self.emg.gesture

    def gesture_at(self, sample):
        return self.emg.gesture_at(sample)

    @property
    def transitions(self):
        """[(sample, class index)] of every change of the true gesture."""
        return self.emg.transitions

    # --- actuators and sensors ---
    def _servo(self, i):
        if not 0 <= i < len(self.hand.servos):
            raise ValueError("servo index %r outside 0..%d" % (i, len(self.hand.servos) - 1))
        return self.hand.servos[i]

    def set_servo_pulse(self, i, pulse_us):
        """Servo i gets `pulse_us` (us) every 20 ms from now on; 0 = no pulses."""
        if pulse_us < 0:
            raise ValueError("servo %d: pulse %r us is negative" % (i, pulse_us))
        self._servo(i).set_pulse(pulse_us)

    def fsr_counts(self, region):
        """Divider reading of FSR `region` now (counts 0..4095)."""
        if not 0 <= region < self.hand.regions:
            raise ValueError("FSR region %r outside 0..%d" % (region, self.hand.regions - 1))
        return fsr.read(self.hand.forces[region], self.t, region)

    def set_motor_duty(self, region, duty_u16):
        """Coin motor of `region`: PWM duty 0..65535 of the 3.3 V supply."""
        if not 0 <= region < len(self.motors):
            raise ValueError("motor region %r outside 0..%d" % (region, len(self.motors) - 1))
        self.motors[region].set_duty(duty_u16)

    # --- readouts ---
    @property
    def angles(self):
        """Servo horn angles (deg): thumb, fingers, wrist."""
        return self.hand.angles

    @property
    def forces(self):
        """Region forces (N)."""
        return list(self.hand.forces)

    @property
    def motor_speeds(self):
        return [m.speed for m in self.motors]

    @property
    def vibration(self):
        """Vibration amplitude per region, 1.0 = the motor at rated voltage."""
        return [m.vibration for m in self.motors]

    @property
    def servo_limit_violations(self):
        return self.hand.violations

    @property
    def motor_overvolt_s(self):
        return sum(m.overvolt_s for m in self.motors)
