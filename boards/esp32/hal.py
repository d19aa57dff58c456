"""HAL for the ESP32 on MicroPython (see pins.py for wiring and the timing design).

Sampling: soft periodic Timer at `fs`; each callback reads one frame of
`read_u16() >> 4` counts (0..4095) into a preallocated array and pushes it.
It tracks an ideal schedule (`MachineHAL._late`) to report `late_max_us` and
`missed` frames (App._losses counts them as lost windows), and ticks the software deadline (`guard`); nothing in it
allocates and its counters saturate below 2**30. Posture across resets: RTC
memory (`RtcRam`, survives reset and deep sleep, not power-off).
"""

from array import array

from machine import ADC, Pin, Timer

from boards.esp32 import pins
from boards.machine_hal import MachineHAL

_SAT = 0x3FFFFFFF


class RtcRam:
    """The posture (device.safety.posture) in `machine.RTC().memory()`: two slots
    of `length` bytes (a record of up to 11 servos) side by side in one image,
    loaded from the RTC memory at start (so the slot not written keeps its
    record); a save copies one slot into the image and writes the image (a
    reset during it tears only that slot). Writes allocation-free."""

    slots = 2

    def __init__(self, rtc, length=32):
        self.rtc = rtc
        self.len = length
        self.image = bytearray(2 * length)
        try:
            b = rtc.memory()
            for j in range(min(len(b), len(self.image))):
                self.image[j] = b[j]
        except Exception:
            pass

    def save(self, i, buf):
        im = self.image
        o = i * self.len
        for j in range(len(buf)):
            im[o + j] = buf[j]
        self.rtc.memory(im)

    def load(self, i):
        b = self.rtc.memory()
        o = i * self.len
        if not b or len(b) < o + self.len:
            return None
        return bytes(b[o:o + self.len])


def _adc(pin):
    a = ADC(Pin(pin))
    a.atten(ADC.ATTN_11DB)
    return a


class Esp32HAL(MachineHAL):
    supply_mv = pins.MOTOR_SUPPLY_MV

    def __init__(self, fs=pins.FS_HZ):
        pins.check()
        if not 100 <= fs <= 4000:
            raise ValueError("Esp32HAL: fs %r Hz outside 100..4000" % (fs,))
        self.fs = fs
        self.period_us = 1000000 // fs
        self.missed = 0
        self.late_max_us = 0
        self._a0 = _adc(pins.EMG_ADC_PINS[0])
        self._a1 = _adc(pins.EMG_ADC_PINS[1])
        self._a2 = _adc(pins.EMG_ADC_PINS[2])
        self._fsr = [_adc(p) for p in pins.FSR_ADC_PINS]
        self._frame = array("H", (0, 0, 0))
        self._init_outputs(pins)         # servo/motor PWM, LED
        self.frames = 0
        self._tick_cb = self._tick
        import machine
        if hasattr(machine, "RTC"):
            try:
                self.posture_fast = RtcRam(machine.RTC())
            except Exception:
                self.posture_fast = None

    def _tick(self, _t):
        # scheduled (soft) callback: MachineHAL._sample, then the frame count; no allocation
        self._sample()
        n = self.frames
        self.frames = 0 if n == _SAT else n + 1      # wraps below 2**30, never a long int

    def start_emg(self, ring):
        self._begin_emg(ring)
        self._timer = Timer(pins.SAMPLE_TIMER_ID)
        self._timer.init(mode=Timer.PERIODIC, freq=self.fs, callback=self._tick_cb)

    # stop_emg, poll, ticks_us, servo/motor/status outputs: MachineHAL
    def fsr_read(self, region):
        return self._fsr[region].read_u16() >> 4
