"""What every board HAL shares, machine-free (MicroPython and CircuitPython):
the HAL's fixed sizes and the output range checks.

Pulse limits come from `device.hand_config` (module values, us); duties are
16-bit (`DUTY_FULL` = 100 %). The checks allocate nothing unless they raise.
"""

from device.hand_config import PULSE_LIMIT_MAX_US as PULSE_MAX_US
from device.hand_config import PULSE_LIMIT_MIN_US as PULSE_MIN_US

DUTY_FULL = 65535                 # duty_u16 / duty_cycle at 100 %


def check_pulse_us(index, pulse_us):
    """ValueError unless `pulse_us` is 0 (output off) or PULSE_MIN_US..PULSE_MAX_US."""
    if pulse_us and not PULSE_MIN_US <= pulse_us <= PULSE_MAX_US:
        raise ValueError("servo %d: pulse %r us outside %d..%d"
                         % (index, pulse_us, PULSE_MIN_US, PULSE_MAX_US))


def check_duty_u16(region, duty_u16):
    """ValueError unless `duty_u16` is 0..DUTY_FULL."""
    if not 0 <= duty_u16 <= DUTY_FULL:
        raise ValueError("motor %d: duty %r outside 0..%d" % (region, duty_u16, DUTY_FULL))


class BoardHAL:
    """Sizes common to the boards: 3 EMG channels of 12-bit counts (0..4095),
    3 servos, 3 FSR regions of 12-bit counts. A subclass sets `supply_mv`."""
    channels = 3
    adc_min = 0
    adc_max = 4095
    servos = 3
    regions = 3
    fsr_max = 4095
