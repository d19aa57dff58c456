"""Test doubles for the device loop (CPython and MicroPython): the one fake
HAL of the tests, with a one-object world, a scripted classifier, a posture
slot store in RAM and `run_locked` (windows under heap_lock). Allocation-free
per call.

FakeHAL world: region r is touched when its servo (REGION_SERVO) passes
`contact_dd[r]` (deci-degrees; -1 = nothing there); the FSR then reads
`stiffness` counts per deci-degree of further closing (clamped to 4095).

FakeHAL options (keyword arguments): `adc_min`/`adc_max` (counts: a signed
ADC), `fsr_max` (counts), `posture_store`/`posture_fast` (the board's
posture stores; None: the board's default), `tick_guard` (poll ticks the
App's software deadline `hal.guard` once per frame while sampling, as a
board's sampling IRQ does), `log` (length of `log`, which records every
write in order: LOG_SERVO + 100000 * servo + pulse_us, LOG_MOTOR + 100000 *
region + duty_u16; `nlog` entries so far).
"""

from array import array

from device.ringbuf import RingBuffer

LOG_SERVO = 1000000     # FakeHAL.log entry kinds (see the module docstring)
LOG_MOTOR = 2000000


class FakeHAL:
    channels = 3
    fs = 2000
    servos = 3
    regions = 3
    supply_mv = 3300

    def __init__(self, region_servo=(0, 1, 1), closing_sign=(1, 1), adc_min=0, adc_max=4095, fsr_max=4095,
                 posture_store=None, posture_fast=None, tick_guard=False, log=0):
        self.adc_min = adc_min
        self.adc_max = adc_max
        self.fsr_max = fsr_max
        self.posture_store = posture_store
        self.posture_fast = posture_fast
        self.tick_guard = tick_guard
        self.guard = None                   # App.start sets it
        self.log = array("i", [0] * log)
        self.nlog = 0
        self.ring = None
        self.frame = array("H", [2048, 2048, 2048])
        self.t_us = 0
        self.period_us = 500
        self.pulse = array("i", [-1, -1, -1])
        self.pulse_writes = 0
        self.pulse_min = array("i", [100000, 100000, 100000])
        self.pulse_max = array("i", [-1, -1, -1])
        self.duty = array("i", [0, 0, 0])
        self.duty_max = 0
        self.fsr = array("i", [0, 0, 0])
        self.contact_dd = array("i", [-1, -1, -1])
        self.stiffness = 8
        self.angle = array("i", [0, 0, 0])
        self.region_servo = array("i", region_servo)
        self.closing_sign = array("i", closing_sign)
        self.p0 = array("i", [600, 600, 550])
        self.p180 = array("i", [2400, 2400, 2450])
        self.status_code = -1
        self.emg_on = False
        self.seed = 12345
        self.amp = 200
        self.lp = array("i", [0, 0, 0])     # the noise, low-passed (EMG is band-limited, not white)
        self.lowpass = True                  # False: the raw white noise (+/-amp counts)
        self.fail_fsr = -1

    def start_emg(self, ring):
        self.ring = ring
        self.emg_on = True

    def stop_emg(self):
        self.emg_on = False

    def poll(self):
        # one frame of deterministic noise around mid-scale per call, low-passed
        # (y = (3 y + 2 e) / 4): white noise is what a stuck ADC makes (device.safety.plausible)
        if self.emg_on:
            for c in range(3):
                self.seed = (self.seed * 75 + 74) % 65537
                e = self.seed % (2 * self.amp + 1) - self.amp
                y = (3 * self.lp[c] + 2 * e) >> 2 if self.lowpass else e
                self.lp[c] = y
                self.frame[c] = 2048 + y
            self.ring.push_frame(self.frame)
            if self.tick_guard and self.guard is not None:
                self.guard.tick(1)
        self.t_us += self.period_us

    def ticks_us(self):
        return self.t_us

    def _log(self, entry):
        if len(self.log):               # a full log raises IndexError: make it longer
            self.log[self.nlog] = entry
            self.nlog += 1

    def servo_pulse_us(self, index, pulse_us):
        self.pulse[index] = pulse_us
        self.pulse_writes += 1
        self._log(LOG_SERVO + 100000 * index + pulse_us)
        if pulse_us:
            if pulse_us < self.pulse_min[index]:
                self.pulse_min[index] = pulse_us
            if pulse_us > self.pulse_max[index]:
                self.pulse_max[index] = pulse_us
            # invert the calibrated map to know where the servo is (deci-degrees)
            d = self.p180[index] - self.p0[index]
            self.angle[index] = (pulse_us - self.p0[index]) * 1800 // d

    def fsr_read(self, region):
        if region == self.fail_fsr:
            raise OSError(5)
        c = self.contact_dd[region]
        if c < 0:
            return self.fsr[region]
        s = self.region_servo[region]
        depth = (self.angle[s] - c) * self.closing_sign[s]
        if depth <= 0:
            return self.fsr[region]
        v = self.fsr[region] + depth * self.stiffness
        return 4095 if v > 4095 else v

    def motor_duty(self, region, duty_u16):
        if not 0 <= duty_u16 <= 65535:
            raise ValueError("duty out of range")
        self.duty[region] = duty_u16
        self._log(LOG_MOTOR + 100000 * region + duty_u16)
        if duty_u16 > self.duty_max:
            self.duty_max = duty_u16

    def status(self, code):
        self.status_code = code


class FakeModel:
    channels = 3
    fs = 2000
    window = 128
    hop = 64
    adc_min = 0
    adc_max = 4095
    class_names = ("rest", "open", "grasp", "wrist_cw", "wrist_ccw")
    source = "fake"


class ScriptedClassifier:
    """Classifier stand-in: each ready window returns the next scripted class.
    `script` is a bytes-like of class indices, `conf` the Q14 confidence of
    every window (array or int). After the script ends it repeats the last."""

    def __init__(self, script, conf=16000, model=None):
        self.model = model or FakeModel()
        m = self.model
        self.ring = RingBuffer(m.channels, m.window, m.hop, m.adc_min, m.adc_max)
        self.script = bytearray(script)
        if isinstance(conf, int):
            conf = array("i", [conf] * len(self.script))
        self.conf = conf
        self.i = 0
        self.confidence = 0
        self.activity = array("i", [16 * 150] * m.channels)
        self.clipped = array("i", [0] * m.channels)     # samples at an ADC rail
        self.raise_at = -1
        self.base = 0

    def reset(self):
        self.ring.clear()

    def step(self):
        s = self.ring.next_window()
        if s < 0:
            return -1
        self.base = s
        i = self.i
        if i == self.raise_at:
            self.i = i + 1
            raise RuntimeError("scripted failure")
        last = len(self.script) - 1
        j = i if i < last else last
        self.i = i + 1
        self.confidence = self.conf[j]
        return self.script[j]


class RamStore:
    """A posture slot store (device.safety.posture: `slots`, `load`, `save`) in
    preallocated RAM: `save` copies `buf` into slot i (`nbytes` each),
    allocation-free; `writes` counts the saves."""
    slots = 2

    def __init__(self, nbytes):
        self.d = [bytearray(nbytes), bytearray(nbytes)]
        self.writes = 0

    def load(self, i):
        return bytes(self.d[i])

    def save(self, i, buf):
        d = self.d[i]
        for j in range(len(buf)):
            d[j] = buf[j]
        self.writes += 1


def run_locked(app, n):
    """Step `app` until it has processed `n` windows, the heap locked (MicroPython)."""
    import micropython
    micropython.heap_lock()
    try:
        while app.windows < n:
            app.step()
    finally:
        micropython.heap_unlock()
