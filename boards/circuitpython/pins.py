"""Adafruit Feather M4 Express (SAMD51J19, 120 MHz) on CircuitPython: wiring.

Six analog inputs A0-A5 (12-bit ADC, `AnalogIn.value` is 0..65535, the HAL
uses `value >> 4` = 0..4095): EMG on A0-A2, FSR dividers on A3-A5, so no
external ADC is needed on this board.

Sampling: CircuitPython has no user interrupts, and its only microsecond
clock, `time.monotonic_ns()`, returns long integers (heap allocation). So
`poll()` acquires one hop of frames in a burst, pacing frames with a busy
loop of `spin` iterations; after every CAL_HOPS bursts the HAL measures the
bursts with `supervisor.ticks_ms()` and corrects `spin` toward the sample
period. No sample is taken while a window is being processed, so the
samples are continuous within a hop with a gap (the processing time,
`App.busy_us`) between hops. FS_HZ is 1000 to keep the burst loop within
the interpreter's speed; weights must be trained for the same rate.

PWM (pwmio): servos at 50 Hz on D5, D6, D9; coin motors at MOTOR_PWM_HZ on
D10, D11, D12 (CircuitPython raises at start-up if two pins need one timer
at different frequencies). Status LED: D13 (board.LED).
"""

FS_HZ = 1000
EMG_PINS = ("A0", "A1", "A2")
FSR_PINS = ("A3", "A4", "A5")
SERVO_PINS = ("D5", "D6", "D9")
SERVO_PWM_HZ = 50
SERVO_PERIOD_US = 20000
MOTOR_PINS = ("D10", "D11", "D12")
MOTOR_PWM_HZ = 20000
MOTOR_SUPPLY_MV = 3300
STATUS_LED = "LED"

SPIN_INIT = 20                   # busy-loop iterations per frame before calibration
CAL_HOPS = 16                    # bursts per spin correction
