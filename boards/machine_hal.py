"""Shared part of the `machine`-module HALs (Pico, ESP32): servo and coin-motor
PWM (`machine.PWM`, duty_u16), the status LED (on: running or the boot-error
blink phase), stopping the sampling timer, idling, the microsecond clock and
the hardware watchdog (`watchdog(ms)` -> `machine.WDT`, started by
`device.board_main` only once the application runs). Each board's hal.py
adds its sampling timer/IRQ (`start_emg`, `_tick`, which calls `_sample`:
one frame from the three EMG ADCs `_a0`.. `_a2`, a tick of the software
deadline `guard` and, through `_late`, the count of the samples a late IRQ
could not take in `missed`), FSR reading, pin set-up and its reset-surviving
RAM for the posture (`posture_fast`).
"""

import time

import machine
from machine import PWM, Pin

from boards.hal_common import DUTY_FULL, BoardHAL, check_duty_u16, check_pulse_us

try:
    from time import ticks_add, ticks_diff
except ImportError:                      # only for CPython tools that import this file
    def ticks_diff(a, b):
        return a - b

    def ticks_add(a, b):
        return a + b

LATE_PERIODS = 4        # a sampling call this many periods behind its schedule: the samples in between are lost
_SAT = 0x3FFFFFFF
# the sampling IRQ's clock: time.ticks_us on a board; a `machine` module with its own
# ticks_us (the tests' stand-in: simulated time, one period per timer fire) takes precedence
_irq_us = getattr(machine, "ticks_us", None) or time.ticks_us


class MachineHAL(BoardHAL):
    guard = None            # device.safety.watchdog.Guard, ticked by the sampling IRQ
    missed = 0              # samples the sampling IRQ could not take (`_late`; App._losses reads it)
    late_max_us = 0         # worst lateness of a sampling call below LATE_PERIODS periods
    period_us = 500
    _due = 0
    posture_store = None    # None: device.board_main uses a file (device.safety.posture.FileStore)
    posture_fast = None     # reset-surviving RAM, set by the board HAL if the chip has it

    def watchdog(self, timeout_ms):
        """Start the hardware watchdog (it cannot be stopped again); None if
        this port has none."""
        wdt = getattr(machine, "WDT", None)
        if wdt is None:
            return None
        return wdt(timeout=timeout_ms)

    def _init_outputs(self, pins):
        """Servos at SERVO_PWM_HZ and motors at MOTOR_PWM_HZ (duty 0), the LED if
        the board has one; no timer, no ring yet. `pins` is the board's pins module."""
        self._servo_period_us = pins.SERVO_PERIOD_US
        self._servo = [PWM(Pin(p), freq=pins.SERVO_PWM_HZ, duty_u16=0) for p in pins.SERVO_PINS]
        self._motor = [PWM(Pin(p), freq=pins.MOTOR_PWM_HZ, duty_u16=0) for p in pins.MOTOR_PINS]
        try:
            self._led = Pin(pins.STATUS_LED, Pin.OUT, value=0)
        except (ValueError, TypeError):
            self._led = None
        self._timer = None
        self._ring = None

    def _schedule(self, period_us):
        """Start the sampling schedule (`start_emg`): the first call is due
        one period from now."""
        self.period_us = period_us
        self._due = ticks_add(_irq_us(), period_us)

    def _begin_emg(self, ring):
        """What a board's `start_emg` does before it starts its timer: `ring`
        checked (3 channels: the ADCs `_sample` reads), sampling stopped, the
        ring kept, the schedule started."""
        if ring.channels != 3:
            raise ValueError("%s samples 3 EMG channels, the ring has %d" % (type(self).__name__, ring.channels))
        self.stop_emg()
        self._ring = ring
        self._schedule(self.period_us)

    def _late(self):
        """Called by the sampling IRQ before it takes a frame: a call more
        than LATE_PERIODS periods behind its schedule (the IRQ was held off:
        interrupts disabled by a flash write, a long critical section) counts
        the periods in between as `missed` samples and resynchronises;
        `late_max_us` is the worst lateness below that. Allocation-free,
        counters saturate below 2**30."""
        now = _irq_us()
        late = ticks_diff(now, self._due)
        p = self.period_us
        if late > LATE_PERIODS * p:
            m = self.missed + late // p
            self.missed = m if m < _SAT else _SAT
            self._due = now
            late = 0
        elif late > self.late_max_us:
            self.late_max_us = late
        self._due = ticks_add(self._due, p)

    def _sample(self):
        """The sampling IRQ's work: `_late`, one frame of the three EMG ADCs
        (`read_u16() >> 4`: 0..4095) into the ring, a deadline tick. No
        allocation, no exception (a hard IRQ on the Pico)."""
        self._late()
        f = self._frame
        f[0] = self._a0.read_u16() >> 4
        f[1] = self._a1.read_u16() >> 4
        f[2] = self._a2.read_u16() >> 4
        self._ring.push_frame(f)
        g = self.guard
        if g is not None:
            g.tick(1)

    def stop_emg(self):
        if self._timer is not None:
            self._timer.deinit()
            self._timer = None

    def poll(self):
        machine.idle()          # sleep until the next interrupt (the sampling timer)

    def ticks_us(self):
        return time.ticks_us()

    def servo_pulse_us(self, index, pulse_us):
        check_pulse_us(index, pulse_us)
        self._servo[index].duty_u16(pulse_us * DUTY_FULL // self._servo_period_us)

    def motor_duty(self, region, duty_u16):
        check_duty_u16(region, duty_u16)
        self._motor[region].duty_u16(duty_u16)

    def status(self, code):
        if self._led is not None:
            self._led(1 if code == 1 or code == 3 or code == 4 else 0)   # device.hal: 1 run, 3 boot-error blink, 4 store-fault blink
