"""HAL for CircuitPython (Feather M4 Express; see pins.py): analogio + pwmio.

`poll()` fills the ring with one hop of frames in a paced burst (no user
interrupts on CircuitPython), ticks the software deadline (`guard`) and
recalibrates the pacing from `supervisor.ticks_ms()`. Between two bursts the
loop processes a window and no sample is taken (by design, not counted); a
gap longer than GAP_HOPS hops (the loop held up: a collection, an nvm write,
the link) counts the samples beyond that in `missed` (App._losses: lost
windows). `ticks_us()` is a
microsecond clock wrapping at 2**30 (accumulated from the 2**29-ms
`supervisor.ticks_ms`, so `device.ticks.ticks_diff` works across its wrap).
Watchdog: `microcontroller.watchdog` (RESET mode). Posture store:
`microcontroller.nvm` (`NvmStore`; the file system is read-only to code).
Allocation-free after construction.
"""

from array import array

import analogio
import board
import pwmio
import supervisor

from boards.circuitpython import pins
from boards.hal_common import DUTY_FULL, BoardHAL, check_duty_u16, check_pulse_us

_TICKS_MASK = (1 << 29) - 1      # supervisor.ticks_ms() wraps at 2**29
_US_MASK = (1 << 30) - 1         # ticks_us() wraps at 2**30 (device.ticks)
_CAL_MS_MAX = 1 << 28            # burst time (ms) counted per calibration at most
_SPIN_MAX = 100000               # busy-loop iterations per frame at most
GAP_HOPS = 4                     # a gap between two bursts longer than this many hops: samples lost
_GAP_MS_MAX = 1 << 17            # a gap counted as at most this (ms): x 4000 Hz stays below 2**30
_SAT = 0x3FFFFFFF
_SLOT_BYTES = 32                 # NvmStore slot (a posture record of up to 11 servos)
_CAL_SCALE = 8191                # ms figures scaled below this: _SPIN_MAX x 8191 < 2**30


class NvmStore:
    """The posture (device.safety.posture) in `microcontroller.nvm`: two slots of
    `length` bytes (a record of up to 11 servos), slot i at offset + i *
    (len(nvm) - offset) // 2,
    so the two halves of the nvm hold the two slots. A power cut while a
    slot's bytes are programmed tears only that slot. The nvm is flash
    emulated by erasing and rewriting a whole erase unit: where both halves
    lie in one unit (SAMD51: 8 KB nvm, one 8 KB block; RP2040: one 4 KB
    sector) a cut during that erase can lose both slots; restore() then
    finds no valid record (R_EMPTY/R_INVALID), never a wrong posture."""

    slots = 2

    def __init__(self, nvm, length=_SLOT_BYTES, offset=0):
        self.nvm = nvm
        self.len = length
        half = (len(nvm) - offset) // 2
        if half < length:
            raise ValueError("nvm of %d bytes holds no two %d-byte records" % (len(nvm), length))
        self.offs = (offset, offset + half)

    def load(self, i):
        o = self.offs[i]
        return bytes(self.nvm[o:o + self.len])

    def save(self, i, buf):
        o = self.offs[i]
        self.nvm[o:o + len(buf)] = buf


def _pin(name):
    if not hasattr(board, name):
        raise ValueError("board has no pin %s (pins.py)" % name)
    return getattr(board, name)


class CircuitPythonHAL(BoardHAL):
    supply_mv = pins.MOTOR_SUPPLY_MV
    guard = None
    posture_fast = None

    def __init__(self, fs=pins.FS_HZ):
        if not 100 <= fs <= 4000:
            raise ValueError("CircuitPythonHAL: fs %r Hz outside 100..4000" % (fs,))
        self.fs = fs
        self.hop = 0
        self._a0 = analogio.AnalogIn(_pin(pins.EMG_PINS[0]))
        self._a1 = analogio.AnalogIn(_pin(pins.EMG_PINS[1]))
        self._a2 = analogio.AnalogIn(_pin(pins.EMG_PINS[2]))
        self._fsr = [analogio.AnalogIn(_pin(p)) for p in pins.FSR_PINS]
        self._servo = [pwmio.PWMOut(_pin(p), frequency=pins.SERVO_PWM_HZ, duty_cycle=0)
                       for p in pins.SERVO_PINS]
        self._motor = [pwmio.PWMOut(_pin(p), frequency=pins.MOTOR_PWM_HZ, duty_cycle=0)
                       for p in pins.MOTOR_PINS]
        self._led = None
        if hasattr(board, pins.STATUS_LED):
            import digitalio
            self._led = digitalio.DigitalInOut(getattr(board, pins.STATUS_LED))
            self._led.switch_to_output(value=False)
        self._frame = array("H", (0, 0, 0))
        self._ring = None
        self.spin = pins.SPIN_INIT
        self._cal_ms = 0          # measured burst time since the last correction (ms)
        self._cal_frames = 0      # frames in those bursts
        self.bursts = 0
        self.missed = 0           # samples not taken: gaps between bursts longer than GAP_HOPS hops
        self._hop_ms = 0
        self._end_ms = -1         # end of the last burst (ms), -1: none since start_emg
        self._ms = supervisor.ticks_ms()
        self._us = 0
        self.posture_store = None
        try:
            import microcontroller
            if microcontroller.nvm is not None and len(microcontroller.nvm) >= 2 * _SLOT_BYTES:
                self.posture_store = NvmStore(microcontroller.nvm)
        except (ImportError, AttributeError):
            pass

    def watchdog(self, timeout_ms):
        """Start `microcontroller.watchdog` in RESET mode; None if absent."""
        try:
            import microcontroller
            import watchdog
            w = microcontroller.watchdog
            w.timeout = timeout_ms / 1000
            w.mode = watchdog.WatchDogMode.RESET
            return w
        except (ImportError, AttributeError, NotImplementedError, ValueError):
            return None

    def start_emg(self, ring):
        if ring.channels != 3:
            raise ValueError("CircuitPythonHAL samples 3 EMG channels, the ring has %d" % ring.channels)
        self._ring = ring
        self.hop = ring.hop
        self._hop_ms = GAP_HOPS * ring.hop * 1000 // self.fs
        self._end_ms = -1

    def stop_emg(self):
        self._ring = None

    def poll(self):
        """Acquire frames until a window is ready (at most one hop), paced by `spin`."""
        ring = self._ring
        if ring is None:
            return
        f = self._frame
        a0 = self._a0
        a1 = self._a1
        a2 = self._a2
        spin = self.spin
        n = 0
        t0 = supervisor.ticks_ms()
        e = self._end_ms
        if e >= 0:
            # the loop held up beyond GAP_HOPS hops since the last burst: those samples are lost
            excess = ((t0 - e) & _TICKS_MASK) - self._hop_ms
            if excess > 0:
                m = self.missed + (excess if excess < _GAP_MS_MAX else _GAP_MS_MAX) * self.fs // 1000
                self.missed = m if m < _SAT else _SAT
        while n < self.hop and not ring.ready():
            f[0] = a0.value >> 4
            f[1] = a1.value >> 4
            f[2] = a2.value >> 4
            ring.push_frame(f)
            n += 1
            for _ in range(spin):
                pass
        ms = self._cal_ms + ((supervisor.ticks_ms() - t0) & _TICKS_MASK)
        self._cal_ms = ms if ms < _CAL_MS_MAX else _CAL_MS_MAX     # a long stall: capped, small int
        self._cal_frames += n
        g = self.guard
        if g is not None:
            g.tick(n)
        self._end_ms = supervisor.ticks_ms()
        self.bursts += 1
        if self.bursts >= pins.CAL_HOPS:
            self._calibrate()

    def _calibrate(self):
        # measured vs. wanted burst time -> correction of `spin`, at most x2 or /2 per round
        want = self._cal_frames * 1000 // self.fs
        got = self._cal_ms
        while want > _CAL_SCALE or got > _CAL_SCALE:    # keep spin * (ms) below 2**30 (a stall)
            want >>= 1
            got >>= 1
        spin = self.spin
        if want > 0:
            if got < want:
                d = spin * (want - got) // (2 * got) if got else spin
                spin += 1 if d < 1 else (spin if d > spin else d)
            elif got > want:
                d = spin * (got - want) // (2 * got)
                spin -= 1 if d < 1 else (spin // 2 if d > spin // 2 else d)
            self.spin = 0 if spin < 0 else (_SPIN_MAX if spin > _SPIN_MAX else spin)
        self._cal_ms = 0
        self._cal_frames = 0
        self.bursts = 0

    def ticks_us(self):
        # millisecond clock in microseconds, wrapping at 2**30 (not at 2**20 ms)
        now = supervisor.ticks_ms()
        d = (now - self._ms) & _TICKS_MASK
        if d > 500000:              # not called for over 8 minutes: count at most that
            d = 500000
        self._ms = now
        u = self._us
        inc = d * 1000                  # <= 5e8 < 2**29
        room = _US_MASK - u
        self._us = inc - room - 1 if inc > room else u + inc    # never forms 2**30
        return self._us

    def servo_pulse_us(self, index, pulse_us):
        check_pulse_us(index, pulse_us)
        self._servo[index].duty_cycle = pulse_us * DUTY_FULL // pins.SERVO_PERIOD_US

    def motor_duty(self, region, duty_u16):
        check_duty_u16(region, duty_u16)
        self._motor[region].duty_cycle = duty_u16

    def fsr_read(self, region):
        return self._fsr[region].value >> 4

    def status(self, code):
        if self._led is not None:
            self._led.value = code == 1 or code == 3 or code == 4     # device.hal: 1 run, 3 boot-error blink, 4 store-fault blink
