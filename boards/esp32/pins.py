"""ESP32 (classic ESP32-WROOM-32 DevKit) on MicroPython: wiring.

ADC: only ADC1 (GPIO32-39) is used: ADC2 cannot be read while WiFi is on.
EMG on GPIO36/VP, 39/VN, 34; FSR dividers on GPIO35, 32, 33 (all ADC1,
11 dB attenuation: about 0..3.1 V). Counts are `read_u16() >> 4` (0..4095).

Sampling: the ESP32 port has soft Timer callbacks only (`hard=True` is
rejected), delivered through the MicroPython scheduler. The HAL runs one
periodic Timer at FS_HZ whose callback reads one frame; the scheduler runs it
between bytecodes, so a frame is late by up to the longest uninterruptible
stretch (a viper kernel, a flash write). The callback measures its own
lateness against an ideal ticks_us schedule: `late_max_us` is the worst seen
and `missed` counts frames that never came (scheduler queue full). Keep WiFi
and BLE off while the hand runs. FS_HZ is 1000 by default: the 3DC data the
project trains on is 1 kHz, and at 1 kHz the callback load (three ADC reads,
~100-150 us) is ~15 % of a core instead of ~30 %. Weights must be trained for
the same rate: `App` refuses a HAL whose `fs` differs from the weights'.

PWM (LEDC): servos at 50 Hz on GPIO25-27, coin motors at MOTOR_PWM_HZ on
GPIO21-23; LEDC gives each frequency its own timer. Strapping pins 0, 2, 5,
12, 15 carry no PWM; 16/17 stay free for PSRAM on WROVER modules.
"""

FS_HZ = 1000                     # EMG sample rate per channel (Hz)
EMG_ADC_PINS = (36, 39, 34)
FSR_ADC_PINS = (35, 32, 33)      # regions 0..2
ADC1_PINS = (32, 33, 34, 35, 36, 37, 38, 39)

SERVO_PINS = (25, 26, 27)        # thumb, fingers, wrist
SERVO_PWM_HZ = 50
SERVO_PERIOD_US = 20000

MOTOR_PINS = (21, 22, 23)
MOTOR_PWM_HZ = 20000
MOTOR_SUPPLY_MV = 3300

SAMPLE_TIMER_ID = 0              # hardware timer group 0 / timer 0 (soft callback)
STATUS_LED = 2                   # on-board LED of most DevKits
STRAPPING = (0, 2, 5, 12, 15)


def check():
    """Raise ValueError for an ADC2 analog pin, a reused pin or PWM on a strapping pin."""
    used = list(EMG_ADC_PINS) + list(FSR_ADC_PINS) + list(SERVO_PINS) + list(MOTOR_PINS)
    for p in used:
        if used.count(p) > 1:
            raise ValueError("pins.py: GPIO%d used twice" % p)
    for p in EMG_ADC_PINS + FSR_ADC_PINS:
        if p not in ADC1_PINS:
            raise ValueError("pins.py: GPIO%d is not an ADC1 input (ADC2 conflicts with WiFi)" % p)
    for p in SERVO_PINS + MOTOR_PINS:
        if p in STRAPPING or p >= 34:
            raise ValueError("pins.py: GPIO%d cannot drive PWM here (strapping or input-only)" % p)
