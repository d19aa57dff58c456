"""Raspberry Pi Pico / Pico W / Pico 2 (RP2040 / RP2350) on MicroPython: wiring.

EMG: the three external ADC inputs GP26-GP28 (ADC0-2), 12-bit, read as
`read_u16() >> 4` (0..4095) by a hard Timer IRQ at FS_HZ into the ring.

FSRs: the Pico has no fourth external ADC input (ADC3 / GP29 measures VSYS/3
on the board, ADC4 is the temperature sensor). The three FSR dividers go to an
MCP3208 (12-bit, 8 channels, SPI, about 2 USD; the 10-bit MCP3008 frames
its command differently and is not supported). One reading is a 3-byte SPI transfer
(~30 us at 1 MHz), so all three regions are read every window with no wait.
(A 74HC4051 multiplexer cannot help: every RP2040 ADC input already carries
EMG. An ADS1115 works too but needs ~1.2 ms per conversion.)

PWM: GPIO n drives slice (n >> 1) & 7, channel A/B = n & 1, and both
channels of a slice share one frequency. Servos (50 Hz) sit on slices 0-1,
coin motors (MOTOR_PWM_HZ) on slices 3-4; `check()` proves they never share.

Wiring: FSR divider = FSR from 3V3 to the MCP3208 input, 10 kOhm to GND.
Each coin motor through a logic-level N-MOSFET (or NPN + 1 kOhm) from the
3V3 rail (MOTOR_SUPPLY_MV) with a flyback diode. Servo signal straight from
the GPIO (3.3 V logic works for hobby servos); servo power from a separate
5-6 V supply with common ground.
"""

FS_HZ = 2000                     # EMG sample rate per channel (Hz)
EMG_ADC_PINS = (26, 27, 28)      # GP26/ADC0, GP27/ADC1, GP28/ADC2

SERVO_PINS = (0, 1, 2)           # thumb, fingers, wrist: PWM slices 0, 0, 1
SERVO_PWM_HZ = 50
SERVO_PERIOD_US = 20000          # 1 / SERVO_PWM_HZ

MOTOR_PINS = (6, 7, 8)           # regions 0..2: PWM slices 3, 3, 4
MOTOR_PWM_HZ = 20000             # above hearing, fine for a MOSFET driver
MOTOR_SUPPLY_MV = 3300           # supply the motor duty is relative to

# MCP3208 on SPI0
FSR_SPI_ID = 0
FSR_SPI_BAUD = 1000000
FSR_SPI_SCK = 18
FSR_SPI_MOSI = 19
FSR_SPI_MISO = 16
FSR_SPI_CS = 17
FSR_ADC_CHANNELS = (0, 1, 2)     # MCP3208 input of regions 0..2

STATUS_LED = "LED"               # on-board LED (Pico and Pico W)


def pwm_slice(gpio):
    """RP2040/RP2350 PWM slice of GPIO 0..15 (the pins used here)."""
    if not 0 <= gpio <= 15:
        raise ValueError("pins.py: PWM pin GP%d outside GP0-GP15 (slice map only checked there)" % gpio)
    return (gpio >> 1) & 7


def check():
    """Raise ValueError if a servo and a motor share a PWM slice or a pin is reused."""
    used = list(EMG_ADC_PINS) + list(SERVO_PINS) + list(MOTOR_PINS) + [
        FSR_SPI_SCK, FSR_SPI_MOSI, FSR_SPI_MISO, FSR_SPI_CS]
    for p in used:
        if used.count(p) > 1:
            raise ValueError("pins.py: GP%d used twice" % p)
    for p in EMG_ADC_PINS:
        if not 26 <= p <= 28:
            raise ValueError("pins.py: EMG pin GP%d is not an ADC input (GP26-GP28)" % p)
    servo = [pwm_slice(p) for p in SERVO_PINS]
    for p in MOTOR_PINS:
        if pwm_slice(p) in servo:
            raise ValueError("pins.py: motor GP%d shares PWM slice %d with a servo" % (p, pwm_slice(p)))
