"""HAL for the Raspberry Pi Pico / Pico 2 on MicroPython (see pins.py for wiring).

Sampling: a hard Timer IRQ at `fs` reads the three ADC inputs into a
preallocated frame (`read_u16() >> 4`: always 0..4095, so `push_frame` can
never raise in the IRQ) and pushes it into the ring. The IRQ allocates
nothing. The loop sleeps in `machine.idle()` between windows.
Servos: 50 Hz PWM, duty_u16 = pulse_us * 65535 // 20000 (integer).
Coin motors: MOTOR_PWM_HZ PWM on other slices. FSRs: MCP3208 over SPI.
"""

from array import array

from machine import ADC, Pin, SPI, Timer

from boards.machine_hal import MachineHAL
from boards.pico import pins


class PicoHAL(MachineHAL):
    supply_mv = pins.MOTOR_SUPPLY_MV

    def __init__(self, fs=pins.FS_HZ):
        pins.check()
        self.fs = fs
        self._a0 = ADC(Pin(pins.EMG_ADC_PINS[0]))
        self._a1 = ADC(Pin(pins.EMG_ADC_PINS[1]))
        self._a2 = ADC(Pin(pins.EMG_ADC_PINS[2]))
        self._frame = array("H", (0, 0, 0))
        self._init_outputs(pins)                         # servo/motor PWM, LED
        self._cs = Pin(pins.FSR_SPI_CS, Pin.OUT, value=1)
        self._spi = SPI(pins.FSR_SPI_ID, baudrate=pins.FSR_SPI_BAUD, polarity=0, phase=0,
                        sck=Pin(pins.FSR_SPI_SCK), mosi=Pin(pins.FSR_SPI_MOSI),
                        miso=Pin(pins.FSR_SPI_MISO))
        self._tx = bytearray(3)
        self._rx = bytearray(3)
        self._fsr_ch = bytes(pins.FSR_ADC_CHANNELS)
        self._tick_cb = self._tick                       # bound once, not per IRQ

    # --- EMG ---
    def _tick(self, _t):
        # hard IRQ: no allocation, no exception (counts are 0..4095 by construction)
        f = self._frame
        f[0] = self._a0.read_u16() >> 4
        f[1] = self._a1.read_u16() >> 4
        f[2] = self._a2.read_u16() >> 4
        self._ring.push_frame(f)

    def start_emg(self, ring):
        if ring.channels != 3:
            raise ValueError("PicoHAL samples 3 EMG channels, the ring has %d" % ring.channels)
        self.stop_emg()
        self._ring = ring
        try:
            self._timer = Timer(-1, mode=Timer.PERIODIC, freq=self.fs, callback=self._tick_cb, hard=True)
        except TypeError:
            raise RuntimeError("this MicroPython has no hard Timer callbacks (need rp2 >= 1.23)")

    # --- FSRs (stop_emg, poll, ticks_us, servo/motor/status outputs: MachineHAL) ---
    def fsr_read(self, region):
        ch = self._fsr_ch[region]
        tx = self._tx
        tx[0] = 0x06 | (ch >> 2)        # start bit, single-ended, D2
        tx[1] = (ch & 3) << 6           # D1 D0
        tx[2] = 0
        self._cs(0)
        self._spi.write_readinto(tx, self._rx)
        self._cs(1)
        rx = self._rx
        return ((rx[1] & 0x0F) << 8) | rx[2]
