"""HAL for the Raspberry Pi Pico / Pico 2 on MicroPython (see pins.py for wiring).

Sampling: a hard Timer IRQ at `fs` reads the three ADC inputs into a
preallocated frame (`read_u16() >> 4`: always 0..4095, so `push_frame` can
never raise in the IRQ), pushes it into the ring and ticks the software
deadline (`guard`: no window for DEADLINE_HOPS hops -> motors off). An IRQ
more than LATE_PERIODS periods behind its schedule (interrupts held off, e.g.
by a flash write) counts the samples it could not take in `missed`
(`MachineHAL._late`), which App._losses turns into lost windows and, when
sustained, a hold. The IRQ allocates nothing and its counters stay below 2**30. The loop sleeps in
`machine.idle()` between windows. Posture across resets: the RP2040's
watchdog scratch registers 0-3 (`ScratchRam`, survive a reset and a
watchdog reset, not power-off).
Servos: 50 Hz PWM, duty_u16 = pulse_us * 65535 // 20000 (integer).
Coin motors: MOTOR_PWM_HZ PWM on other slices. FSRs: MCP3208 over SPI.
"""

from array import array

from machine import ADC, Pin, SPI, Timer

from boards.machine_hal import MachineHAL
from boards.pico import pins

_SCRATCH0 = 0x4005800C          # RP2040 WATCHDOG_SCRATCH0 (4-7 belong to the boot ROM)
_TORN = b"torn"                 # what `load` gives for a slot whose check fails (not empty)


class ScratchRam:
    """The posture (device.safety.posture, 3 servos) in watchdog scratch registers
    0-3: two slots of two words, slot i in registers 2i and 2i+1:
    w0 = a0 | a1 << 12 | (gen & 63) << 24, w1 = a2 | (gen >> 6) << 12 |
    crc14 << 14 (angles 0..4095 deci-degrees, gen the record's u8
    generation, crc14 the low 14 bits of its CRC-32). Every word < 2**30
    (small ints, allocation-free writes); a slot torn by a reset between its
    two words fails its check (`load` -> a non-empty invalid record), the
    other slot holds the window before."""

    slots = 2

    def __init__(self, mem32):
        self.mem = mem32
        # addresses above 2**30 are long ints on the board: computed once here,
        # so a write per window does no long-int arithmetic (no allocation)
        self.addr = [(_SCRATCH0 + 8 * i, _SCRATCH0 + 8 * i + 4) for i in range(2)]

    def save(self, i, buf):
        a0 = (buf[4] | (buf[5] << 8)) & 0xFFF
        a1 = (buf[6] | (buf[7] << 8)) & 0xFFF
        a2 = (buf[8] | (buf[9] << 8)) & 0xFFF
        g = buf[10]
        c = buf[11] | ((buf[12] & 0x3F) << 8)
        w = self.addr[i]
        m = self.mem
        m[w[0]] = a0 | (a1 << 12) | ((g & 0x3F) << 24)
        m[w[1]] = a2 | ((g >> 6) << 12) | (c << 14)

    def load(self, i):
        from device.safety.posture import encode, record_len
        w = self.addr[i]
        m = self.mem
        w0 = m[w[0]]
        w1 = m[w[1]]
        if w0 == 0 and w1 == 0:
            return None                 # cleared at power-on: empty
        buf = bytearray(record_len(3))
        encode(buf, (w0 & 0xFFF, (w0 >> 12) & 0xFFF, w1 & 0xFFF), 3,
               ((w0 >> 24) & 0x3F) | (((w1 >> 12) & 3) << 6))
        if buf[11] | ((buf[12] & 0x3F) << 8) != (w1 >> 14) & 0x3FFF:
            return _TORN
        return buf


class PicoHAL(MachineHAL):
    supply_mv = pins.MOTOR_SUPPLY_MV

    def __init__(self, fs=pins.FS_HZ):
        pins.check()
        self.fs = fs
        self.period_us = 1000000 // fs
        self.missed = 0                                  # samples a late IRQ could not take
        self.late_max_us = 0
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
        import sys
        import machine
        if "RP2040" in getattr(sys.implementation, "_machine", "") and hasattr(machine, "mem32"):
            self.posture_fast = ScratchRam(machine.mem32)

    # --- EMG ---
    def _tick(self, _t):
        # hard IRQ: MachineHAL._sample (a late IRQ, interrupts held off, counts the
        # samples it could not take in `missed`)
        self._sample()

    def start_emg(self, ring):
        self._begin_emg(ring)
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
