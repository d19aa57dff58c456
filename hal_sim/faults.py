"""Fault knobs for the simulated board (the device code itself is unchanged).

    board = SimBoard(world, model)        # App on a SimHAL, posture store, watchdog
    board.boot()                          # power-on: the App starts (saved posture)
    board.run_until(t)                    # the loop runs until world sample t
    board.reset(gap_s=0.5)                # reset: no PWM for gap_s, then a new App
    board.hang(seconds)                   # the loop hangs; the watchdog resets the board
    board.stall(ms)                       # the loop stops for ms, sampling goes on
    board.serve_link()                    # run a device.link.board_loop.Board on `board.link`

- Reset (`reset`): the MCU's outputs stop (servo pulses 0, motors 0) for
  `gap_s` of simulated time (a servo without pulses goes limp after 2 frames
  and a squeezed object pushes it back), then a new `App` boots on the same
  HAL, i.e. the same posture store and reset-surviving RAM
  (`power_off=True` clears the RAM: a power cycle).
- Watchdog (`SimWDT`): fed by the device's `Guard`; `hang` keeps sampling
  (the timer IRQ still runs and ticks the software deadline) without running
  the loop until the watchdog expires, then resets with `BOOT_S` of gap.
- Stall (`stall`): the loop does not run for `ms`; the ring fills (and
  overruns) and the software deadline may trip, as on a board.
- Link (`SimLink`, `SimHost`): an in-memory byte pipe in simulated time; a
  host that goes silent makes `readinto` wait out the link timeout in
  simulated time (the board's servos keep their pulses) and return 0.
Every servo write still passes the world's slew checker (`hal_sim.invariants`).
"""

import numpy as np

from device.link import frames as F
from device import hand_config
from device.link import payloads as PL
from device.link.links import NullLink
from hal_sim.hal import SimHAL

BOOT_S = 0.5            # reset -> first servo pulse of the new firmware (boot + imports)


class SimWDT:
    """`machine.WDT` stand-in on simulated time: `feed()`; `expired()`."""

    def __init__(self, world, timeout_ms):
        self.world = world
        self.timeout_us = timeout_ms * 1000
        self.last_us = world.t_us
        self.feeds = 0

    def feed(self):
        self.last_us = self.world.t_us
        self.feeds += 1

    def expired(self):
        return self.world.t_us - self.last_us > self.timeout_us


class SimBoard:
    """A simulated board running the device App; see the module docstring."""

    def __init__(self, world, model, cfg=None, block=None, watchdog=True):
        self.world = world
        self.model = model
        self.cfg = cfg if cfg is not None else hand_config
        self.hal = SimHAL(world, block=block or model.hop)
        self.watchdog = watchdog
        self.app = None
        self.board = None
        self.link = None
        self.resets = 0
        self.boot_error = None
        self.on_window = None           # callback(app) after every processed window
        self.weights = "device.trained.weights"     # module name a link board boots with (board_main.build)

    # --- life cycle ---
    def boot(self, weights=None):
        """Power-on / after a reset: a new App (or a boot failure with
        `weights` = a module name that does not load)."""
        from device import board_main
        from device.app import App
        hal = self.hal
        if self.watchdog:
            hal.watchdog = lambda ms: SimWDT(self.world, ms)
        if weights is not None or self.link is not None:
            link = self.link
            b = board_main.build(hal, lambda: link if link is not None else NullLink(),
                                 weights=weights or self.weights, cfg=self.cfg)
            self.board = b
            self.app = b.app
            self.boot_error = b.boot_error or None
            return self.app
        app = App(hal, self.model, self.cfg)
        if self.watchdog:
            app.guard.wdt = SimWDT(self.world, self.cfg.WDT_TIMEOUT_MS)
        app.start()
        self.app = app
        return app

    def outputs_off(self):
        """What a reset does to the outputs: no servo pulses, motors off."""
        hal = self.hal
        hal.stop_emg()
        for i in range(hal.servos):
            hal.servo_pulse_us(i, 0)
        for r in range(hal.regions):
            hal.motor_duty(r, 0)

    def idle(self, seconds):
        """Simulated time passes with the firmware not running (no sampling)."""
        n = int(round(seconds * self.world.fs))
        blk = self.hal.block
        while n > 0:
            k = min(blk, n)
            self.world.advance(k)
            n -= k

    def reset(self, gap_s=0.0, power_off=False, weights=None):
        self.resets += 1
        if gap_s > 0 or power_off:
            self.outputs_off()
            self.idle(gap_s)
        if power_off:
            self.hal.posture_fast.power_off()
        self.hal.guard = None
        return self.boot(weights)

    # --- the loop ---
    def step(self):
        if self.board is not None:
            if self.app is None:
                self.board.step()
                return False
            w = self.app.windows
            self.board.step()
            done = self.app.windows != w
        else:
            done = self.app.step()
        if done and self.on_window is not None:
            self.on_window(self.app)
        return done

    def run_until(self, t):
        while self.world.t < t:
            self.step()

    def run_windows(self, n):
        k = 0
        while k < n:
            if self.step():
                k += 1

    def stall(self, ms):
        """The loop stops for `ms` (the sampling IRQ goes on)."""
        end = self.world.t + int(round(ms * self.world.fs / 1000))
        while self.world.t < end:
            self.hal.poll()

    def hang(self, max_s=60.0):
        """The loop hangs until the watchdog resets the board (or max_s)."""
        wdt = self.app.guard.wdt
        end = self.world.t + int(round(max_s * self.world.fs))
        while self.world.t < end:
            self.hal.poll()
            if wdt is not None and wdt.expired():
                return self.reset(BOOT_S)
        return None


class SimLink:
    """In-memory link in simulated time. The host puts bytes in `inbox`
    (`send`); the board's output collects in `outbox`. `readinto` (HIL)
    asks `host.wait(link)` for more bytes; a host that has gone (`host` None
    or `wait` returning False) makes it wait `timeout_ms` of simulated time
    (the board world advances, its servos keep their pulses) and return 0."""

    def __init__(self, world, block, timeout_ms=hand_config.HOST_TIMEOUT_MS):
        self.world = world
        self.block = block
        self.timeout_ms = timeout_ms
        self.inbox = bytearray()
        self.outbox = bytearray()
        self.enc = F.Encoder()
        self.host = None
        self.repl_escape = False

    def send(self, t, payload=b""):
        n = self.enc.frame(t, payload)
        self.inbox += self.enc.buf[:n]

    def write(self, buf, n):
        self.outbox += buf[:n]

    def read_available(self, buf):
        k = min(len(buf), len(self.inbox))
        buf[:k] = self.inbox[:k]
        del self.inbox[:k]
        return k

    def readinto(self, buf, n):
        while not self.inbox:
            if self.host is None or not self.host.wait(self):
                m = int(round(self.timeout_ms * self.world.fs / 1000))
                while m > 0:
                    k = min(self.block, m)
                    self.world.advance(k)
                    m -= k
                return 0
        k = min(n, len(self.inbox))
        buf[:k] = self.inbox[:k]
        del self.inbox[:k]
        return k

    def close(self):
        pass


class HilHost:
    """A HIL host: answers each T_ACTUATORS with one block of FSR counts and
    EMG from its own simulated `emg_world` (the real hand is the board's
    world, which advances by the same block), for `blocks` blocks; then
    `then` ("vanish" or a bytes frame to send, e.g. SET_MODE RUN)."""

    def __init__(self, emg_world, board_world, block, blocks, then="vanish"):
        self.emg = emg_world
        self.board_world = board_world
        self.block = block
        self.blocks = blocks
        self.then = then
        self.dec = F.Decoder()
        self.sent = 0
        self.index = 0
        self.gone = False

    def wait(self, link):
        """Called when the board waits for bytes; False once the host is gone."""
        if self.gone:
            return False
        out = bytes(link.outbox)
        link.outbox.clear()
        dec = self.dec
        i = 0
        want = False
        while True:
            t = dec.poll()
            if t == F.T_ACTUATORS:
                want = True
                continue
            if t != F.NONE:
                continue
            if i >= len(out):
                break
            i = dec.feed(out, i, len(out))
        if not want:
            return True if link.inbox else self._end(link)
        if self.sent >= self.blocks:
            return self._end(link)
        x = self.emg.advance(self.block)
        self.board_world.advance(self.block)
        b = link.enc.buf
        n = PL.put_counts(b, F.HEADER, [0] * 3)
        link.inbox += b[:link.enc.finish(F.C_FSR_IN, n)]
        kind = F.ENC_12 if self.emg.adc_min >= 0 and self.emg.adc_max <= 4095 else F.ENC_S16
        length = PL.put_samples_header(b, F.HEADER, self.index, x.shape[1], x.shape[0], kind)
        data = F.HEADER + F.SAMPLE_HEADER
        for j, v in enumerate(np.asarray(x, dtype=np.int64).ravel().tolist()):
            PL.put_value(b, data, j, v, kind)
        link.inbox += b[:link.enc.finish(F.C_EMG_IN, length)]
        self.index += len(x)
        self.sent += 1
        return True

    def _end(self, link):
        if self.then == "vanish":
            self.gone = True
            return False
        link.inbox += self.then
        self.then = "vanish"
        return True
