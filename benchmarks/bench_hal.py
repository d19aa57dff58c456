"""What the device benchmarks share: a microsecond clock (MicroPython's, or
CPython's `perf_counter_ns` // 1000) and `BenchHAL`, a HAL that does nothing.

Runs on MicroPython and CPython; `benchmarks/mcu_bench.py` stages it on the
emulated boards beside `device_bench.py`.
"""

from array import array

try:
    from time import ticks_diff, ticks_us
except ImportError:     # CPython
    from time import perf_counter_ns

    def ticks_us():
        """Monotonic microseconds."""
        return perf_counter_ns() // 1000

    def ticks_diff(a, b):
        """a - b, microseconds (CPython's clock does not wrap)."""
        return a - b


class BenchHAL:
    """A HAL that does nothing (outputs dropped, FSRs read a light touch); frames
    come from `feed` (or one per `poll`). The board constants are `device.hal.HAL`'s,
    written again: inheriting them left 20.1 KB free instead of 24.9 KB in the heap
    probe (`benchmarks/mcu_bench.py`, microbit-py, PAD 20)."""
    channels = 3
    fs = 2000
    adc_min = 0
    adc_max = 4095
    servos = 3
    regions = 3
    fsr_max = 4095
    supply_mv = 3300

    def __init__(self):
        self.ring = None
        self.t = 0
        self.frame = array("i", [0, 0, 0])
        self.seed = 1
        self.lp = array("i", [0, 0, 0])

    def start_emg(self, ring):
        self.ring = ring

    def stop_emg(self):
        pass

    def poll(self):
        self.feed(1)

    def feed(self, n):
        """Push n frames of noise whose amplitude changes every 1024 frames,
        low-passed (y = (3 y + e) / 4: EMG is band-limited; white noise is what
        a stuck ADC makes, and the plausibility check holds on it)."""
        f = self.frame
        lp = self.lp
        for _ in range(n):
            amp = 100 + 900 * ((self.t >> 10) % 3)
            for c in range(3):
                self.seed = (self.seed * 75 + 74) % 65537
                y = (3 * lp[c] + self.seed % (2 * amp + 1) - amp) >> 2
                lp[c] = y
                f[c] = 2048 + y
            self.ring.push_frame(f)
            self.t += 1

    def ticks_us(self):
        return ticks_us()

    def servo_pulse_us(self, index, pulse_us):
        pass

    def fsr_read(self, region):
        return 600 if region == 1 else 0

    def motor_duty(self, region, duty_u16):
        pass

    def status(self, code):
        pass
