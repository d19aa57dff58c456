"""`SimHAL`: the device HAL (`device.hal.HAL`) on a simulated `World`, in-process.

`poll()` advances the world by `block` samples (default 32 = 16 ms at 2 kHz,
at most one hop) and pushes them into the ring given to `start_emg`, one
`ring.push_frame` per sample, as a board's timer interrupt would
(`push="frame"`), or, by default, as a DMA controller would (`push="dma"`):
the whole block is written into the ring's mirrored buffer at once, with
exactly the slots, write index and frame count `push_frame` would leave
(tests/test_hal_sim.py checks the two paths give the same ring). The clock
is the world's (`ticks_us` wraps at 2**30 like MicroPython's). With a
`Pacer` the run keeps pace with the wall clock.

Every servo pulse the device writes goes through the world's slew checker
(`hal_sim.invariants`). The simulated board has a posture store that
survives resets and power-off (`posture_store`, `hal_sim.flash.MemStore`)
and reset-surviving RAM (`posture_fast`, `SimRtc`, lost at power-off); the
sampling path ticks the device's software deadline (`guard`, set by the
App) like a board's timer IRQ. Fault knobs: `hal_sim.faults`.
"""

import numpy as np

from device.hal import HAL
from hal_sim.flash import MemStore, SimRtc
from hal_sim import clock

DEFAULT_BLOCK = 32
PUSH_MODES = ("dma", "frame")
_RING_FIELDS = ("buf", "slot", "commit", "capacity", "stride", "adc_min", "span", "channels")


class SimHAL(HAL):
    servos = 3
    regions = 3
    fsr_max = 4095
    supply_mv = 3300
    guard = None            # device.safety.watchdog.Guard the sampling path ticks (set by the App)

    def __init__(self, world, block=DEFAULT_BLOCK, pacer=None, push="dma"):
        if not 1 <= block <= 4096:
            raise ValueError("block must be 1..4096 samples, got %r" % (block,))
        if push not in PUSH_MODES:
            raise ValueError("push must be one of %s, got %r" % (PUSH_MODES, push))
        self.push = push
        self.world = world
        self.channels = world.channels
        self.fs = world.fs
        self.adc_min = world.adc_min
        self.adc_max = world.adc_max
        self.block = int(block)
        self.pacer = pacer
        self.ring = None
        self.status_code = 0
        self.polls = 0
        self.posture_store = MemStore()
        self.posture_fast = SimRtc()

    def start_emg(self, ring):
        if ring.channels != self.channels:
            raise ValueError("ring has %d channels, the simulated EMG %d" % (ring.channels, self.channels))
        self.ring = ring
        self._view = None
        if self.push == "dma":
            missing = [f for f in _RING_FIELDS if not hasattr(ring, f)]
            if missing:
                raise ValueError("push='dma' needs a device.ringbuf.RingBuffer (missing %s); use push='frame'"
                                 % ", ".join(missing))
            self._view = np.frombuffer(ring.buf, dtype=np.uint16).reshape(ring.channels, ring.stride)

    def _dma(self, x):
        """Write block x [n, C] into the ring as n push_frame calls would."""
        ring = self.ring
        n = len(x)
        if n == 0:
            return
        lo, span = ring.adc_min, ring.span
        v = x - lo
        if v.min() < 0 or v.max() > span:
            bad = np.argwhere((v < 0) | (v > span))[0]
            raise ValueError("channel %d: ADC count %r outside %d..%d"
                             % (bad[1], int(x[bad[0], bad[1]]), lo, lo + span))
        cap = ring.capacity
        view = self._view
        vt = v.T.astype(np.uint16)
        w = ring.slot()
        done = 0
        while done < n:
            k = min(n - done, cap - w)
            seg = vt[:, done:done + k]
            view[:, w:w + k] = seg
            view[:, w + cap:w + cap + k] = seg
            w += k
            if w == cap:
                w = 0
            done += k
        ring.commit(n)

    def stop_emg(self):
        self.ring = None

    def poll(self):
        x = self.world.advance(self.block)
        self.polls += 1
        ring = self.ring
        if ring is not None:
            if self._view is not None:
                self._dma(x)
            else:
                push = ring.push_frame
                for frame in x.tolist():
                    push(frame)
            g = self.guard
            if g is not None:
                g.tick(len(x))
        if self.pacer is not None:
            self.pacer.wait(self.world.seconds)

    def ticks_us(self):
        return clock.ticks_us(self.world.t_us)

    def servo_pulse_us(self, index, pulse_us):
        self.world.slew.write(index, pulse_us)
        self.world.set_servo_pulse(index, pulse_us)

    def fsr_read(self, region):
        return self.world.fsr_counts(region)

    def motor_duty(self, region, duty_u16):
        self.world.set_motor_duty(region, duty_u16)

    def status(self, code):
        self.status_code = code
