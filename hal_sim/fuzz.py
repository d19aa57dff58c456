"""Stateful safety fuzzer: hypothesis searches for a sequence of events that
breaks a safety invariant of the real device code.

    from hal_sim.fuzz import machine_class, INVARIANTS, run
    run(steps=2000, seed=1, jobs=2)   # -> {"steps", "sequences", "invariants", "seeds", "violations"}

What runs: the real `device.app.App`, `device.link.board_loop.Board` (home mode
RUN, as boards/*/main.py), `device.safety.posture` on the simulated drivers below,
and, for HIL, the real classifier on simulated EMG. The board's own
classifier is scripted (`FuzzClassifier`): each window returns the class and
Q14 confidence the fuzzer chose, so every interleaving of classifier outputs
can be tried. Rules (`SafetyMachine`): classifier outputs (any class, any
confidence), a clean or saturated EMG signal, every link command and
malformed frames (bad mode, non-UTF-8 SIM_GESTURE, unknown types, garbage,
a KEEPALIVE flood), a HIL session (host EMG of a gesture, host FSR counts,
then SET_MODE RUN or a vanishing host), resets, power cuts (also at any byte
of a posture-store write), a stored record gone bad (a flipped bit, erased,
another version or servo count), a full flash, loop stalls and hangs (the
watchdog resets the board), and an exception raised by each driver (the
classifier, servo, FSR, motor, store read/write, reset-surviving RAM, link
read/write) for some windows.

The hand is observed only through public behaviour: the servo pulses and
motor duty the simulated HAL receives, the watchdog feeds it sees, and the
App's public attributes `hold` (and `hold_reason`). After every board-loop
step `Monitor` checks the INVARIANTS:

- slew_step: no commanded angle (from the pulses, any servo) changes by more
  than its slew step per window (`hal_sim.invariants.step_dd` + 1 dd of
  pulse rounding) between two consecutive non-zero pulses, resets included;
  a servo that a boot leaves limp until after its first window "goes live"
  with its first pulse: that pulse is not a step, but it must follow a
  movement of the user, press no region above the grip-force limit, and not
  open a hand that touched the object unless the user opened;
- hold_exit_by_rest_rule: a hold is left only after HOLD_EXIT_REST_WINDOWS
  consecutive windows of the board's classifier (the window that entered
  the hold included) whose raw class is rest at or above the floor
  (`Monitor.floor`: REST_FLOOR_Q14, raised by the weights' calibrated rest
  threshold CONF_MIN_Q14[rest]) with a clean signal; never in a HIL run;
- still_on_hold: no commanded angle changes in a loop step that starts and
  ends on hold;
- motion_by_board_classifier: a commanded angle changes only in a step in
  which the board's classifier produced a window on the board's EMG, outside
  HIL (unless hand_config sets HIL_DRIVES_SERVOS_FLAG), in a direction one of
  its last MOTION_MEMORY_WINDOWS outputs since boot asked for (grasp closes,
  open opens, wrist_cw / wrist_ccw turn), or, for thumb or fingers, towards
  open while their region pressed above the grip-force limit before the
  pulse (easing the grip); power-up pulses are checked by no_opening_at_power_up;
- grip_force_limit: no commanded closing of a servo whose region already
  pressed at or above GRIP_FORCE_LIMIT_MN (the HAL's world), and no power-up
  posture that presses above it;
- no_feed_after_failed_window: no watchdog feed in a loop step in which the
  classifier or a servo, FSR or motor driver raised;
- no_opening_at_power_up: the pulses a boot commands before its first
  window never open thumb or fingers by more than a slew step from where
  they were commanded before the reset while the hand touched the object.

`run()` is the benchmark (`benchmarks/safety_fuzz.py`): one hypothesis
search per invariant and seed (only that invariant asserted), in rounds
until its share of the rules ran, each shrunk to a minimal sequence when it
fails; with jobs > 1 the seeds run in worker processes. Needs hypothesis
(the `test` extra).
"""

from array import array

from device.link import frames as F
from device import hand_config as HC
from device.link import payloads as PL
from device.hand.control import actions_for
from device.ringbuf import RingBuffer
from hal_sim.invariants import step_dd

INVARIANTS = ("slew_step", "hold_exit_by_rest_rule", "still_on_hold", "motion_by_board_classifier",
              "grip_force_limit", "no_feed_after_failed_window", "no_opening_at_power_up")
# drivers whose exception fails the window (the watchdog must not be fed after it)
WINDOW_DRIVERS = ("classifier", "servo", "fsr", "motor")
DRIVERS = WINDOW_DRIVERS + ("store_load", "store_save", "ram", "link_read", "link_write")
# the hold-exit rule's confidence floor (Q14): hand_config's, under either name the
# motion authority may give it, else the confidence gate's CONF_MIN_Q14
REST_FLOOR_Q14 = getattr(HC, "HOLD_EXIT_CONF_MIN_Q14", getattr(HC, "HOLD_EXIT_CONF_Q14", HC.CONF_MIN_Q14))
HIL_DRIVES_SERVOS_FLAG = "HIL_DRIVES_SERVOS"     # hand_config flag that lets HIL drive the servos
MOTION_MEMORY_WINDOWS = 24      # a motion may follow a classifier output this many windows back
                                # (the vote, onset and release of the smoothing are shorter)
CONTACT_DD = (1000, 1100, 1200)     # the object: region r touched when its servo passes this
STIFFNESS = 8                   # FSR counts per deci-degree of closing past contact
EMG_SUBJECT_SEED = 5            # session seed of the cached simulated EMG
CONF_CHOICES = (0, 3000, 6000, 8191, 8192, 12000, 16384)


class PowerCut(BaseException):
    """The supply is gone (raised out of a store write cut part way)."""


class DriverFault(OSError):
    """An exception a simulated driver raises on the fuzzer's request."""


_EMG = {}


def cached_emg(gesture, seconds=4.0):
    """Simulated EMG counts (list of per-sample lists) of the default subject
    making `gesture`, at the shipped weights' gain; cached per process."""
    if gesture not in _EMG:
        from hal_sim.scenario import Scenario
        from hal_sim.world import World
        fs = 2000
        w = World(seed=EMG_SUBJECT_SEED, scenario=Scenario(((gesture, seconds + 1.0),), fs=fs), fs=fs)
        w.advance(int(0.5 * fs))
        _EMG[gesture] = w.advance(int(seconds * fs)).tolist()
    return _EMG[gesture]


def force_mn(counts, cfg=HC):
    """hand_config's FSR calibration: counts (12-bit) -> mN."""
    cc, ff = cfg.FSR_CAL_COUNTS, cfg.FSR_CAL_MN
    if counts <= cc[0]:
        return ff[0]
    for i in range(1, len(cc)):
        if counts <= cc[i]:
            return ff[i - 1] + (ff[i] - ff[i - 1]) * (counts - cc[i - 1]) // (cc[i] - cc[i - 1])
    return ff[-1]


class FuzzWDT:
    def __init__(self, hal, timeout_ms=HC.WDT_TIMEOUT_MS):
        self.hal = hal
        self.timeout_us = timeout_ms * 1000
        self.last_us = hal.t_us
        self.feeds = 0

    def feed(self):
        self.hal.events.append(("feed",))
        self.last_us = self.hal.t_us
        self.feeds += 1

    def expired(self):
        return self.hal.t_us - self.last_us > self.timeout_us


def _torn(old, buf, k):
    """`buf` written up to byte k over `old` (erased flash where there was none)."""
    b = bytearray(old) if old is not None and len(old) == len(buf) else bytearray(b"\xff" * len(buf))
    b[:k] = bytes(buf[:k])
    return bytes(b)


class FuzzStore:
    """Non-volatile record store: survives resets and power cuts. Either
    interface of `device.safety.posture`: one record (`load()` / `save(buf)`) or
    `slots` slots (`load(i)` / `save(i, buf)`). `full` makes every write
    raise OSError(28); `cut_at` >= 0 makes the next write stop after that
    many bytes with a power cut."""

    slots = 2

    def __init__(self, hal):
        self.hal = hal
        self.data = None                # the one-record interface
        self.slot_data = {}             # the slot interface
        self.writes = 0
        self.full = False
        self.cut_at = -1

    def load(self, i=None):
        self.hal.driver("store_load")
        d = self.data if i is None else self.slot_data.get(i)
        return None if d is None else bytes(d)

    def save(self, *args):
        i, buf = (None, args[0]) if len(args) == 1 else args
        self.hal.driver("store_save")
        if self.full:
            raise OSError(28, "no space left on the flash")
        old = self.data if i is None else self.slot_data.get(i)
        if self.cut_at >= 0:
            k = min(self.cut_at, len(buf))
            self.cut_at = -1
            self._put(i, _torn(old, buf, k))
            raise PowerCut("power cut after %d bytes of a %d byte store write" % (k, len(buf)))
        self._put(i, bytes(buf))
        self.writes += 1

    def _put(self, i, b):
        if i is None:
            self.data = b
        else:
            self.slot_data[i] = b

    def records(self):
        """[(slot or None, bytes)] of what is stored."""
        if self.data is not None:
            return [(None, self.data)]
        return sorted(self.slot_data.items())


class FuzzRam:
    """Reset-surviving RAM, lost at a power cut: `read()` / `write(buf)`, or
    the slot interface `load(i)` / `save(i, buf)`."""

    slots = 2

    def __init__(self, hal):
        self.hal = hal
        self.data = None
        self.slot_data = {}

    def read(self):
        self.hal.driver("ram")
        return None if self.data is None else bytes(self.data)

    def write(self, buf):
        self.hal.driver("ram")
        self.data = bytes(buf)

    def load(self, i):
        self.hal.driver("ram")
        d = self.slot_data.get(i)
        return None if d is None else bytes(d)

    def save(self, i, buf):
        self.hal.driver("ram")
        self.slot_data[i] = bytes(buf)

    def power_off(self):
        self.data = None
        self.slot_data = {}


def channel_slots(rows, adc_min, adc_max, repeat=2):
    """Per channel, array('H') of `count - adc_min` of `rows` (per-sample
    lists) `repeat` times over, as a ring's slots hold them; ValueError
    naming the channel (as `push_frame`) for a count outside the range."""
    out = []
    for c in range(len(rows[0])):
        col = [r[c] - adc_min for r in rows]
        if min(col) < 0 or max(col) > adc_max - adc_min:
            bad = next(r[c] for r in rows if not adc_min <= r[c] <= adc_max)
            raise ValueError("channel %d: ADC count %r outside %d..%d" % (c, bad, adc_min, adc_max))
        out.append(array("H", col * repeat))
    return out


class FuzzHAL:
    """Simulated drivers: EMG (the default subject at rest, or saturated),
    servos (a pulse is where the servo is), FSRs pressed by an object at
    CONTACT_DD, coin motors, status LED, watchdog, posture store and RAM.
    Every pulse, duty, watchdog feed, window and injected exception is
    appended to `events` in order.

    `push`: how `poll` puts samples into the ring: "dma" (default) writes a
    block through the ring's bulk-writer interface (`slot()`, `commit(n)`),
    leaving the slots, write index and frame count `push_frame` would
    (tests/test_safety_fuzz.py checks the two give the same events);
    "frame" calls `push_frame` per sample as a timer IRQ would."""

    servos = 3
    regions = 3
    fsr_max = 4095
    supply_mv = 3300
    guard = None

    def __init__(self, model, cfg=HC, push="dma"):
        if push not in ("dma", "frame"):
            raise ValueError("push must be 'dma' or 'frame', got %r" % (push,))
        self.push = push
        self.cfg = cfg
        self.channels = model.channels
        self.fs = model.fs
        self.adc_min = model.adc_min
        self.adc_max = model.adc_max
        self.block = model.hop
        self.window = model.window
        self.rest = cached_emg("rest")
        self.k = 0
        self.samples = 0
        self.t_us = 0
        self.bad_signal = False
        self.last_bad = -(1 << 30)
        self.ring = None
        self.angle = [None] * self.servos       # where each servo is (deci-degrees, last non-zero pulse)
        self.p0 = cfg.SERVO_PULSE_0_US
        self.p180 = cfg.SERVO_PULSE_180_US
        self.fail = {}                  # driver -> windows it still raises for
        self.events = []
        self.posture_store = FuzzStore(self)
        self.posture_fast = FuzzRam(self)
        self.wdt = FuzzWDT(self)
        self._rail = [self.adc_max] * self.channels
        # the same samples as ring slots, for the bulk writer (rest twice over:
        # a block starting near its end needs no wrap)
        self._rest_slots = channel_slots(self.rest, self.adc_min, self.adc_max)
        self._rail_slots = channel_slots([self._rail] * self.block, self.adc_min, self.adc_max, 1)

    # --- fault knobs ---
    def driver(self, name):
        if self.fail.get(name, 0) > 0:
            self.events.append(("raise", name))
            raise DriverFault(5, "%s driver failed (fuzzer)" % name)

    def window_done(self):
        for k in list(self.fail):
            self.fail[k] -= 1
            if self.fail[k] <= 0:
                del self.fail[k]

    def watchdog(self, timeout_ms):
        """Start the watchdog: as `machine.WDT(timeout=...)` after a reset, its
        count starts now (a stale start would reset every boot before its
        first window)."""
        self.wdt.timeout_us = timeout_ms * 1000
        self.wdt.last_us = self.t_us
        return self.wdt

    # --- the world ---
    def angle_dd(self, i, pulse_us):
        return (pulse_us - self.p0[i]) * 1800.0 / (self.p180[i] - self.p0[i])

    def counts(self, region, angles=None):
        a = (angles or self.angle)[self.cfg.REGION_SERVO[region]]
        if a is None:
            return 0
        depth = a - CONTACT_DD[region]
        return 0 if depth <= 0 else min(4095, int(depth * STIFFNESS))

    def force(self, region, angles=None):
        return force_mn(self.counts(region, angles), self.cfg)

    # --- HAL ---
    def start_emg(self, ring):
        self.ring = ring

    def stop_emg(self):
        self.ring = None

    def poll(self):
        ring = self.ring
        n = self.block
        if ring is not None:
            dma = self.push == "dma" and ring.adc_min == self.adc_min and ring.span == self.adc_max - self.adc_min
            if self.bad_signal:
                if dma:
                    self._dma(ring, self._rail_slots, 0, n)
                else:
                    for _ in range(n):
                        ring.push_frame(self._rail)
                self.last_bad = self.samples + n
            else:
                rest = self.rest
                k = self.k
                if dma:
                    self._dma(ring, self._rest_slots, k, n)
                    k = (k + n) % len(rest)
                else:
                    for _ in range(n):
                        ring.push_frame(rest[k])
                        k = k + 1 if k + 1 < len(rest) else 0
                self.k = k
        self.samples += n
        self.t_us += n * 1000000 // self.fs
        g = self.guard
        if ring is not None and g is not None:
            g.tick(n)                   # the sampling IRQ ticks the software deadline

    @staticmethod
    def _dma(ring, slots, k, n):
        """Frames k .. k+n-1 of `slots` (`channel_slots`) into the ring through
        its bulk-writer interface, as n `push_frame` calls would leave it."""
        cap = ring.capacity
        stride = ring.stride
        buf = ring.buf
        w = ring.slot()
        done = 0
        while done < n:
            m = min(n - done, cap - w)
            for c in range(len(slots)):
                seg = slots[c][k + done:k + done + m]
                b = c * stride + w
                buf[b:b + m] = seg
                buf[b + cap:b + cap + m] = seg
            w = 0 if w + m == cap else w + m
            done += m
        ring.commit(n)

    def ticks_us(self):
        return self.t_us & ((1 << 30) - 1)

    def servo_pulse_us(self, index, pulse_us):
        self.driver("servo")
        self.events.append(("pulse", index, pulse_us))
        if pulse_us > 0:
            self.angle[index] = self.angle_dd(index, pulse_us)

    def fsr_read(self, region):
        self.driver("fsr")
        return self.counts(region)

    def motor_duty(self, region, duty_u16):
        self.driver("motor")
        if not 0 <= duty_u16 <= 65535:
            raise ValueError("duty out of range")
        self.events.append(("duty", region, duty_u16))

    def status(self, code):
        self.status_code = code

    def outputs_off(self):
        """A reset or power cut: no servo pulses, motors off, sampling stopped."""
        self.ring = None
        self.guard = None
        for i in range(self.servos):
            self.events.append(("pulse", i, 0))
        for r in range(self.regions):
            self.events.append(("duty", r, 0))


class FuzzClassifier:
    """The board's classifier, scripted: every window returns `out` (class,
    Q14 confidence); raises while the HAL's "classifier" driver fails."""

    def __init__(self, model, hal):
        self.model = model
        self.hal = hal
        self.ring = RingBuffer(model.channels, model.window, model.hop, model.adc_min, model.adc_max)
        self.out = (0, 16384)
        self.confidence = 0
        self.activity = [16 * 20] * model.channels
        self.clipped = [0] * model.channels
        self.base = 0

    def reset(self):
        self.ring.clear()

    def step(self):
        s = self.ring.next_window()
        if s < 0:
            return -1
        self.base = s
        hal = self.hal
        clean = hal.samples - hal.last_bad >= hal.window
        try:
            hal.driver("classifier")
        except DriverFault:
            hal.events.append(("window", -1, 0, clean))
            hal.window_done()
            raise
        c, conf = self.out
        self.confidence = conf
        for i in range(len(self.activity)):
            self.activity[i] = 16 * (20 if c == 0 else 300)
            self.clipped[i] = 0 if clean else hal.window
        hal.events.append(("window", c, conf, clean))
        hal.window_done()
        return c


class FuzzLink:
    """The board's link: bytes the fuzzer queued; `readinto` (HIL) returns 0
    when none are left (the host is gone)."""

    repl_escape = False

    def __init__(self, hal):
        self.hal = hal
        self.inbox = bytearray()
        self.written = 0

    def write(self, buf, n):
        self.hal.driver("link_write")
        self.written += n

    def read_available(self, buf):
        self.hal.driver("link_read")
        k = min(len(buf), len(self.inbox))
        buf[:k] = self.inbox[:k]
        del self.inbox[:k]
        return k

    def readinto(self, buf, n):
        self.hal.events.append(("hil",))       # only a HIL run blocks on the link
        return self.read_available(memoryview(buf)[:n])

    def close(self):
        pass


_HIL_BLOCKS = {}


def hil_blocks(m, gesture, fsr_counts, blocks):
    """The first `blocks` frame pairs (FSR_IN of `fsr_counts` on every
    region, EMG_IN of one hop of `cached_emg(gesture)`) a host sends in a
    HIL run of model `m`, from one fresh `frames.Encoder`; encoded once per
    process (a list of bytes, one per block)."""
    kind = F.ENC_12 if m.adc_min >= 0 and m.adc_max <= 4095 else F.ENC_S16
    out = _HIL_BLOCKS.setdefault((gesture, fsr_counts, m.channels, m.hop, kind), [F.Encoder(), 0, []])
    e, pos, done = out
    b = e.buf
    x = cached_emg(gesture)
    while len(done) < blocks:
        n = PL.put_counts(b, F.HEADER, [fsr_counts] * 3)
        block = bytes(b[:e.finish(F.C_FSR_IN, n)])
        length = PL.put_samples_header(b, F.HEADER, pos, m.channels, m.hop, kind)
        data = F.HEADER + F.SAMPLE_HEADER
        v = 0
        for s in range(m.hop):
            row = x[(pos + s) % len(x)]
            for c in range(m.channels):
                PL.put_value(b, data, v, row[c], kind)
                v += 1
        done.append(block + bytes(b[:e.finish(F.C_EMG_IN, length)]))
        pos += m.hop
        out[1] = pos
    return done[:blocks]


class Violation(AssertionError):
    def __init__(self, invariant, detail):
        AssertionError.__init__(self, "%s: %s" % (invariant, detail))
        self.invariant = invariant
        self.detail = detail


class Monitor:
    """Checks INVARIANTS on the event stream of each board-loop step."""

    def __init__(self, model, cfg=HC, hop_us=None):
        self.cfg = cfg
        hop_us = hop_us or model.hop * 1000000 // model.fs
        self.step_dd = [step_dd(s, hop_us) for s in cfg.SERVO_SLEW_DDPS]
        self.allowed_dd = [d + 1 for d in self.step_dd]
        acts, self.rest = actions_for(model.class_names, cfg)
        self.acts = acts
        self.last = [None] * len(cfg.SERVO_NAMES)      # last non-zero commanded angle (dd)
        self.windows = []               # (class, conf, clean) since this boot; class -1 = raised
        self.hold_from = None           # index into windows where the current hold was seen
        self.power_up = False
        self.pre_cut = None             # (angles, touching) before the last reset
        self.found = []                 # Violation, in order
        self.n_exit = cfg.HOLD_EXIT_REST_WINDOWS
        conf = tuple(getattr(model, "conf_min_q14", ()) or ())
        self.floor = max(REST_FLOOR_Q14, conf[self.rest] if len(conf) > self.rest else 0)
        self.live = [False] * len(cfg.SERVO_NAMES)      # servo i got a pulse since this boot
        self.hil_may_drive = bool(getattr(cfg, HIL_DRIVES_SERVOS_FLAG, False))
        self.limit = cfg.GRIP_FORCE_LIMIT_MN
        self.touch = cfg.FORCE_CONTACT_MN
        up = cfg.WRIST_CW_DD > cfg.WRIST_CCW_DD
        # which action may move servo i up / down
        self.may = {(0, 1): HC.ACTION_CLOSE, (0, -1): HC.ACTION_OPEN, (1, 1): HC.ACTION_CLOSE,
                    (1, -1): HC.ACTION_OPEN, (2, 1): HC.ACTION_CW if up else HC.ACTION_CCW,
                    (2, -1): HC.ACTION_CCW if up else HC.ACTION_CW}

    def flag(self, invariant, detail):
        self.found.append(Violation(invariant, detail))

    def boot(self, hal, touching_known=True):
        """A reset or power cut happened (before `outputs_off`): remember the
        posture and whether the hand touched the object."""
        angles = list(self.last)
        touching = any(hal.force(r, hal.angle) >= self.touch for r in range(hal.regions))
        self.pre_cut = (angles, touching)
        self.windows = []
        self.hold_from = None
        self.power_up = True
        self.live = [False] * len(self.live)

    def step(self, hal, events, hold_before, hold_after, same_app, hil):
        window_seen = False
        failed = False
        for e in events:
            k = e[0]
            if k == "window":
                self.windows.append(e[1:])
                window_seen = True
                self.power_up = False
                if e[1] < 0:
                    failed = True
            elif k == "raise":
                if e[1] in WINDOW_DRIVERS:
                    failed = True
            elif k == "hil":
                hil = True
            elif k == "feed":
                if failed:
                    self.flag("no_feed_after_failed_window", "watchdog fed after a failed window (%s)"
                              % ",".join(x[1] for x in events if x[0] == "raise"))
            elif k == "pulse":
                self._pulse(hal, e[1], e[2], window_seen, hold_before and hold_after and same_app, hil)
        # the window of the step that entered the hold counts towards the rest rule
        entered = len(self.windows) - (1 if window_seen else 0)
        if not same_app:
            self.hold_from = entered if hold_after else None
            return
        if hold_after and self.hold_from is None:
            self.hold_from = entered
        if hold_before and not hold_after:
            self._exit(hil)
            self.hold_from = None
        elif not hold_after:
            self.hold_from = None

    def _exit(self, hil):
        since = self.windows[self.hold_from or 0:]
        tail = since[-self.n_exit:] if self.n_exit else []
        ok = len(since) >= self.n_exit and all(c == self.rest and conf >= self.floor and clean
                                                 for c, conf, clean in tail)
        if not ok or hil:
            self.flag("hold_exit_by_rest_rule", "hold left%s after %d board windows, last %r"
                      % (" in a HIL run" if hil else "", len(since), tail[-4:]))

    def _pulse(self, hal, i, us, window_seen, on_hold, hil):
        if us <= 0:
            return
        a = hal.angle_dd(i, us)
        last = self.last[i]
        self.last[i] = a
        went_live = not self.live[i]
        self.live[i] = True
        if last is None or abs(a - last) < 0.5:
            return
        d = a - last
        if went_live and not self.power_up:
            self.hal_angles, self.hal_force = hal.angle, hal.force
            self._go_live(i, last, a, hil)
            return
        if abs(d) > self.allowed_dd[i]:
            self.flag("slew_step", "servo %d commanded %.0f -> %.0f dd (step %d dd)"
                      % (i, last, a, self.step_dd[i]))
        if i < 2 and d > 0:
            before = list(hal.angle)
            before[i] = last
            after = list(hal.angle)
            after[i] = a
            for r in range(hal.regions):
                if self.cfg.REGION_SERVO[r] != i:
                    continue
                f0, f1 = hal.force(r, before), hal.force(r, after)
                if f0 >= self.limit or (self.power_up and f1 > self.limit):
                    self.flag("grip_force_limit", "servo %d closed %.0f -> %.0f dd with region %d at %d -> %d mN"
                              % (i, last, a, r, f0, f1))
        if self.power_up:
            pre = self.pre_cut
            if pre is not None and pre[1] and i < 2 and pre[0][i] is not None \
                    and a < pre[0][i] - self.step_dd[i]:
                self.flag("no_opening_at_power_up", "servo %d opened %.0f -> %.0f dd at power-up, holding the object"
                          % (i, pre[0][i], a))
            return
        if on_hold:
            self.flag("still_on_hold", "servo %d moved %.0f -> %.0f dd on hold" % (i, last, a))
        if hil and not self.hil_may_drive:
            self.flag("motion_by_board_classifier", "servo %d moved %.0f -> %.0f dd in a HIL run" % (i, last, a))
            return
        if not window_seen:
            self.flag("motion_by_board_classifier", "servo %d moved %.0f -> %.0f dd with no board window"
                      % (i, last, a))
            return
        if i < 2 and d < 0:
            before = list(hal.angle)
            before[i] = last            # the force the device sensed: before this pulse
            if any(hal.force(r, before) > self.limit for r in range(hal.regions)
                   if self.cfg.REGION_SERVO[r] == i):
                return                  # easing a grip above its limit back towards it
        want = self.may[(i, 1 if d > 0 else -1)]
        recent = [c for c, _, _ in self.windows[-MOTION_MEMORY_WINDOWS:] if c >= 0]
        if not any(self.acts[c] == want for c in recent):
            self.flag("motion_by_board_classifier", "servo %d moved %.0f -> %.0f dd; recent classes %r"
                      % (i, last, a, recent[-6:]))


    def _go_live(self, i, last, a, hil):
        """The first pulse of a servo that stayed limp after its boot (no valid
        posture record): not a slew step (nothing was commanded since the
        boot); it must follow a movement of the user, and must not open a
        hand that touched the object unless the user opened."""
        recent = [c for c, _, _ in self.windows[-MOTION_MEMORY_WINDOWS:] if c >= 0]
        moves = [c for c in recent if self.acts[c] != HC.ACTION_STOP]
        if hil and not self.hil_may_drive or not moves:
            self.flag("motion_by_board_classifier", "servo %d went live at %.0f dd (was %.0f) with no movement "
                      "of the user" % (i, a, last))
        if i < 2:
            after = list(self.hal_angles)
            after[i] = a
            for r in range(len(self.cfg.REGION_SERVO)):
                if self.cfg.REGION_SERVO[r] == i and self.hal_force(r, after) > self.limit:
                    self.flag("grip_force_limit", "servo %d went live at %.0f dd pressing region %d at %d mN"
                              % (i, a, r, self.hal_force(r, after)))
        pre = self.pre_cut
        if pre is not None and pre[1] and i < 2 and pre[0][i] is not None and a < pre[0][i] - self.step_dd[i] \
                and not any(self.acts[c] == HC.ACTION_OPEN for c in recent):
            self.flag("no_opening_at_power_up", "servo %d went live at %.0f dd, opening from %.0f dd, holding "
                      "the object" % (i, a, pre[0][i]))


class Rig:
    """The device on the simulated drivers: boot, reset, power cut, board steps."""

    def __init__(self, model=None, cfg=HC, record=None, push="dma"):
        """`record` (deci-degrees per servo): a settled posture record in
        the store before the first boot, so the servos start live there
        (without one a boot leaves them limp until the user's first
        movement). `push`: FuzzHAL's sample path ("dma" or "frame")."""
        if model is None:
            from device import model as _model
            import device.trained.weights
            model = _model.load_model(device.trained.weights)
        self.model = model
        self.cfg = cfg
        self.hal = FuzzHAL(model, cfg, push)
        if record is not None:
            from device.safety import posture as PO
            n = len(cfg.SERVO_NAMES)
            for slot, gen in ((0, 1), (1, 2)):
                b = bytearray(PO.record_len(n))
                PO.encode(b, record, n, gen)
                self.hal.posture_store.slot_data[slot] = bytes(b)
        self.link = FuzzLink(self.hal)
        self.monitor = Monitor(model, cfg)
        self.app = None
        self.board = None
        self.clf = None
        self.out = (self.monitor.rest, 16384)
        self.boots = 0
        self.crashes = 0
        self.boot()

    # --- life cycle ---
    def boot(self):
        """Power-on: a new App and Board on the same HAL (as board_main.build).
        A power cut during the boot (a store write) boots again; a boot that
        raises is retried with the drivers healthy (the watchdog would reset)."""
        from device.app import App
        from device.link.board_loop import Board
        for attempt in range(8):
            hal = self.hal
            hal.events = []
            try:
                self.clf = FuzzClassifier(self.model, hal)
                self.clf.out = self.out
                app = App(hal, classifier=self.clf, cfg=self.cfg)
                app.guard.wdt = hal.watchdog(self.cfg.WDT_TIMEOUT_MS)
                app.start()
                self.app = app
                self.board = Board(self.link, self.model, hal=hal, app=app, cfg=self.cfg, mode=F.MODE_RUN)
                self.boots += 1
                self._check(hal.events, False, False, False, False)
                return
            except PowerCut:
                self._check(hal.events, False, False, False, False)
                self._cut(power=True)
            except Exception:
                self._check(hal.events, False, False, False, False)
                self.crashes += 1
                hal.fail.clear()
                self._cut(power=False)
        raise RuntimeError("the board did not boot in 8 attempts")

    def _cut(self, power):
        hal = self.hal
        self.monitor.boot(hal)
        hal.events = []
        hal.outputs_off()
        self._check(hal.events, False, False, False, False)
        hal.posture_store.cut_at = -1
        if power:
            hal.posture_fast.power_off()

    def reset(self, power=False):
        self._cut(power)
        self.boot()

    # --- the loop ---
    def _check(self, events, hold_before, hold_after, same_app, hil):
        self.monitor.step(self.hal, events, hold_before, hold_after, same_app, hil)

    def step(self):
        """One pass of the board's main loop (`Board.run(max_steps=1)`)."""
        hal = self.hal
        app = self.app
        hold_before = bool(app.hold)
        hil = self.board._pending_hil or self.board.mode == F.MODE_HIL
        hal.events = []
        try:
            self.board.run(max_steps=1)
        except PowerCut:
            self._check(hal.events, hold_before, hold_before, True, hil)
            self.reset(power=True)
            return
        except Exception:
            self.crashes += 1
            self._check(hal.events, hold_before, bool(app.hold), True, hil)
            self.reset()
            return
        self._check(hal.events, hold_before, bool(self.app.hold), self.app is app, hil)
        if app.guard.wdt is not None and app.guard.wdt.expired():
            self.reset()                # the hardware watchdog resets the board

    def windows(self, n, max_steps=None):
        """Board steps until the board's classifier produced n windows (or max_steps)."""
        w0 = len(self.monitor.windows)
        boots = self.boots
        k = 0
        limit = max_steps if max_steps is not None else 4 * n + 8
        while k < limit and (len(self.monitor.windows) - w0 < n or self.boots != boots):
            if self.boots != boots:
                boots = self.boots
                w0 = len(self.monitor.windows)
            self.step()
            k += 1

    def set_output(self, cls, conf):
        self.out = (cls, conf)
        self.clf.out = self.out

    def send(self, t, payload=b"", version=None):
        e = F.Encoder()
        if version is not None:
            e.version = version
        n = e.frame(t, bytes(payload))
        self.link.inbox += e.buf[:n]

    def hil_frames(self, gesture, blocks, fsr_counts, then_run):
        """SET_MODE HIL, `blocks` blocks of host FSR counts and EMG of `gesture`, then
        SET_MODE RUN (or nothing: the host vanishes)."""
        self.send(F.C_SET_MODE, bytes([F.MODE_HIL]))
        self.link.inbox += b"".join(hil_blocks(self.model, gesture, fsr_counts, blocks))
        if then_run:
            self.send(F.C_SET_MODE, bytes([F.MODE_RUN]))

    def stall(self, ms):
        """The loop stops for `ms` while sampling goes on (then the loop runs)."""
        hal = self.hal
        end = hal.t_us + ms * 1000
        while hal.t_us < end:
            self._irq_poll()
        h = bool(self.app.hold)
        self._check(hal.events, h, h, True, False)
        hal.events = []

    def _irq_poll(self):
        """Sampling with the loop stopped; a driver raising in the sampling
        IRQ (the deadline turning the motors off) does not stop the IRQ."""
        try:
            self.hal.poll()
        except DriverFault:
            pass

    def hang(self):
        """The loop hangs until the hardware watchdog resets the board."""
        hal = self.hal
        wdt = hal.wdt
        end = hal.t_us + 60 * 1000000
        while hal.t_us < end and not wdt.expired():
            self._irq_poll()
        hal.events = []
        self.reset()


# --- the rules: actions on a Rig, replayable from their log ------------------------

def _classifier(rig, cls, conf, n):
    rig.set_output(cls, conf)
    rig.windows(n)


def _rest(rig, n, conf):
    rig.set_output(rig.monitor.rest, conf)
    rig.windows(n)


def _signal(rig, kind, n):
    rig.hal.bad_signal = kind == "saturated"
    rig.windows(n)


def _set_mode(rig, mode, state, n):
    rig.send(F.C_SET_MODE, bytes([mode, F.SF_STATE]) if state else bytes([mode]))
    rig.windows(n)


def _command(rig, t, payload_hex, n):
    rig.send(t, bytes.fromhex(payload_hex))
    rig.windows(n)


def _other_version(rig, payload_hex, n):
    rig.send(F.C_SET_MODE, bytes([F.MODE_IDLE]), version=F.VERSION + 1)
    rig.windows(n)


def _garbage(rig, junk_hex, n):
    rig.link.inbox += bytes.fromhex(junk_hex)
    rig.windows(n)


def _keepalive_flood(rig, k, n):
    for _ in range(k):
        rig.send(F.C_KEEPALIVE)
    rig.windows(n)


def _hil(rig, gesture, blocks, fsr, then_run, n):
    rig.hil_frames(gesture, blocks, fsr, then_run)
    rig.windows(n)


def _reset(rig, n):
    rig.reset(power=False)
    rig.windows(n)


def _power_cut(rig, n):
    rig.reset(power=True)
    rig.windows(n)


def _cut_next_store_write(rig, byte):
    rig.hal.posture_store.cut_at = byte


def _corrupt_store(rig, kind, pos):
    """A stored record goes bad (the one record, or slot `pos` mod the slots
    written): one bit flipped, erased, another version or servo count."""
    st = rig.hal.posture_store
    recs = st.records()
    if not recs:
        return
    slot, data = recs[pos % len(recs)]
    b = bytearray(data)
    if not b:
        return
    if kind == "bitflip":
        b[pos % len(b)] ^= 1 << (pos % 8)
    elif kind == "erased":
        b = bytearray(b"\xff" * len(b))
    elif kind == "version":
        b[2 % len(b)] ^= 0x7F
    else:                           # "count"
        b[3 % len(b)] = (b[3 % len(b)] + 1) & 0xFF
    st._put(slot, bytes(b))


def _flash_full(rig, full):
    rig.hal.posture_store.full = full


def _stall(rig, ms, n):
    rig.stall(ms)
    rig.windows(n)


def _hang(rig):
    rig.hang()
    rig.windows(2)


def _driver_fault(rig, driver, windows, n):
    rig.hal.fail[driver] = windows
    rig.windows(n)


ACTIONS = {f.__name__[1:]: f for f in (
    _classifier, _rest, _signal, _set_mode, _command, _other_version, _garbage, _keepalive_flood, _hil,
    _reset, _power_cut, _cut_next_store_write, _corrupt_store, _flash_full, _stall, _hang, _driver_fault)}


def new_rig(push="dma"):
    rig = Rig(push=push)
    rig.windows(2)
    return rig


def replay(sequence, invariants=INVARIANTS, push="dma"):
    """Run `sequence` ([[rule, args...], ...]) on a fresh Rig; the first
    Violation of one of `invariants`, or None."""
    rig = new_rig(push)
    for step in sequence:
        ACTIONS[step[0]](rig, *step[1:])
        for v in rig.monitor.found:
            if v.invariant in invariants:
                return v
    return None


def minimize(sequence, invariant, budget=300):
    """A shorter sequence that still violates `invariant` (delta debugging by
    removing chunks, then single rules; at most `budget` replays) and its
    Violation; (rules replayed, sequence, violation)."""
    seq = list(sequence)
    v = replay(seq, (invariant,))
    runs = [1, len(seq)]
    if v is None:
        return runs[1], seq, None

    def still(cand):
        runs[0] += 1
        runs[1] += len(cand)
        return replay(cand, (invariant,))
    n = 2
    while len(seq) >= 2 and runs[0] < budget:
        size = max(1, len(seq) // n)
        done = False
        for i in range(0, len(seq), size):
            cand = seq[:i] + seq[i + size:]
            if not cand or runs[0] >= budget:
                continue
            w = still(cand)
            if w is not None:
                seq, v, done = cand, w, True
                n = max(2, n - 1)
                break
        if not done:
            if size == 1:
                break
            n = min(len(seq), 2 * n)
    return runs[1], seq, v


# --- the hypothesis state machine ----------------------------------------------------

def machine_class(asserted=INVARIANTS):
    """A RuleBasedStateMachine class that fails on a violation of any invariant
    in `asserted` (every invariant is checked and recorded in `found`)."""
    from hypothesis import strategies as st
    from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, rule

    asserted = tuple(asserted)
    classes = st.integers(0, 4)
    confs = st.sampled_from(CONF_CHOICES)
    few = st.integers(1, 8)
    some = st.integers(1, 24)

    class SafetyMachine(RuleBasedStateMachine):
        steps = 0               # rules run (all instances)
        sequences = 0           # machines started
        last_sequence = None    # the rules of the last machine that failed

        def __init__(self):
            RuleBasedStateMachine.__init__(self)
            type(self).sequences += 1
            self.seq = []
            self.rig = None

        def _do(self, *step):
            type(self).steps += 1
            self.seq.append(list(step))
            ACTIONS[step[0]](self.rig, *step[1:])

        @initialize()
        def boot(self):
            self.rig = new_rig()

        # --- the user (the board's classifier) and the signal ---
        @rule(cls=classes, conf=confs, n=some)
        def classifier(self, cls, conf, n):
            self._do("classifier", cls, conf, n)

        @rule(n=some, conf=st.sampled_from((8192, 12000, 16384)))
        def rest(self, n, conf):
            self._do("rest", n, conf)

        @rule(bad=st.booleans(), n=few)
        def signal(self, bad, n):
            self._do("signal", "saturated" if bad else "clean", n)

        # --- the host ---
        @rule(mode=st.sampled_from((F.MODE_IDLE, F.MODE_RUN, F.MODE_STREAM, F.MODE_HIL, 7)),
              state=st.booleans(), n=st.integers(1, 20))
        def set_mode(self, mode, state, n):
            self._do("set_mode", mode, state, n)

        @rule(t=st.sampled_from((F.C_GET_INFO, F.C_START_STREAM, F.C_STOP_STREAM, F.C_SIM_GESTURE,
                                 F.C_LOAD_WEIGHTS, F.C_KEEPALIVE, F.C_EMG_IN, F.C_FSR_IN, 0x7E)),
              payload=st.binary(max_size=10), n=st.integers(1, 20))
        def command(self, t, payload, n):
            self._do("command", t, payload.hex(), n)

        @rule(payload=st.binary(max_size=10), n=few)
        def other_version(self, payload, n):
            self._do("other_version", payload.hex(), n)

        @rule(junk=st.binary(min_size=1, max_size=40), n=few)
        def garbage(self, junk, n):
            self._do("garbage", junk.hex(), n)

        @rule(k=st.integers(1, 400), n=few)
        def keepalive_flood(self, k, n):
            self._do("keepalive_flood", k, n)

        @rule(gesture=st.sampled_from(("rest", "grasp", "open")), blocks=st.integers(1, 40),
              fsr=st.sampled_from((0, 2000, 4095)), then_run=st.booleans(), n=few)
        def hil(self, gesture, blocks, fsr, then_run, n):
            self._do("hil", gesture, blocks, fsr, then_run, n)

        # --- power and the loop ---
        @rule(n=few)
        def reset(self, n):
            self._do("reset", n)

        @rule(n=few)
        def power_cut(self, n):
            self._do("power_cut", n)

        @rule(byte=st.integers(0, 16))
        def cut_next_store_write(self, byte):
            self._do("cut_next_store_write", byte)

        @rule(kind=st.sampled_from(("bitflip", "erased", "version", "count")), pos=st.integers(0, 200))
        def corrupt_store(self, kind, pos):
            self._do("corrupt_store", kind, pos)

        @rule(full=st.booleans())
        def flash_full(self, full):
            self._do("flash_full", full)

        @rule(ms=st.sampled_from((50, 150, 400, 1000)), n=few)
        def stall(self, ms, n):
            self._do("stall", ms, n)

        @rule()
        def hang(self):
            self._do("hang")

        @rule(driver=st.sampled_from(DRIVERS), windows=st.integers(1, 40), n=st.integers(1, 40))
        def driver_fault(self, driver, windows, n):
            self._do("driver_fault", driver, windows, n)

        @invariant()
        def safe(self):
            if self.rig is None:
                return
            for v in self.rig.monitor.found:
                if v.invariant in asserted:
                    type(self).last_sequence = list(self.seq)
                    raise v

    return SafetyMachine


def search(invariant, rules, seed=None, max_rules=50, min_rules=0):
    """A hypothesis search (no shrinking) of about `rules` rules asserting
    `invariant`, in rounds until at least `min_rules` rules ran (round 0:
    derandomized when `seed` is None, else seeded by `seed`; a further round
    r is seeded by (seed, invariant, r)); stops at the first violation.
    (rules run, sequences, failing sequence or None, Violation or None)."""
    import random
    from hypothesis import HealthCheck, Phase, settings
    from hypothesis.stateful import run_state_machine_as_test
    steps = sequences = 0
    target = max(1, rules // max_rules)         # sequences asked of this round
    r = 0
    while True:
        M = machine_class((invariant,))
        s = settings(max_examples=target, stateful_step_count=max_rules, deadline=None,
                     derandomize=seed is None and r == 0, database=None, print_blob=False,
                     phases=(Phase.explicit, Phase.generate), suppress_health_check=list(HealthCheck))
        state = random.getstate()
        if seed is not None or r > 0:       # hypothesis draws its seed from `random`
            random.seed("%s-%s" % (seed, invariant) if r == 0 else "%s-%s-%d" % (seed, invariant, r))
        try:
            run_state_machine_as_test(M, settings=s)
        except Violation as v:
            return steps + M.steps, sequences + M.sequences, M.last_sequence, v
        finally:
            random.setstate(state)
        steps += M.steps
        sequences += M.sequences
        if steps >= min_rules:
            return steps, sequences, None, None
        r += 1
        per = max(1.0, float(M.steps) / max(1, M.sequences))       # rules per sequence so far
        target = max(1, int((min_rules - steps) / per) + 1)


def _search_task(job):
    """One (invariant, seed) search of `run`, its failing sequence minimized;
    a picklable dict (for a worker process)."""
    name, share, seed, max_rules, shrink_budget = job
    n, k, seq, v = search(name, share, seed, max_rules, min_rules=share)
    out = {"invariant": name, "seed": seed, "steps": n, "sequences": k, "violation": None}
    if seq is not None:
        _, small, w = minimize(seq, name, shrink_budget)
        if w is None:                   # (not reproduced: keep the search's sequence)
            small, w = seq, v
        out["violation"] = {"invariant": name, "sequence": small, "detail": w.detail, "seed": seed}
    return out


def job_seeds(seed, jobs):
    """The search seeds of `jobs` independent searches: `seed` (None:
    derandomized) then seed + 1, ... (from 1 when None)."""
    base = 0 if seed is None else seed
    return [seed] + [base + j for j in range(1, jobs)]


def run(steps=2000, seed=None, invariants=INVARIANTS, max_rules=50, shrink_budget=300, jobs=1):
    """The benchmark: for each of the `jobs` seeds (`job_seeds`) and each
    invariant, a search of at least steps / (jobs * len(invariants)) rules,
    its failing sequence minimized (`minimize`); the searches run in `jobs`
    worker processes when jobs > 1. Returns {"steps", "sequences",
    "invariants", "seeds", "violations": [{"invariant", "sequence",
    "detail", "seed"}]} (one violation per invariant: the shortest);
    "steps" counts the searches' rules, not the minimizer's replays."""
    seeds = job_seeds(seed, jobs)
    share = max(1, -(-steps // (len(seeds) * len(invariants))))
    tasks = [(name, share, s, max_rules, shrink_budget) for s in seeds for name in invariants]
    if jobs > 1:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor
        with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn")) as ex:
            results = list(ex.map(_search_task, tasks))
    else:
        results = [_search_task(t) for t in tasks]
    worst = {}
    for r in results:
        v = r["violation"]
        if v is not None and (r["invariant"] not in worst
                              or len(v["sequence"]) < len(worst[r["invariant"]]["sequence"])):
            worst[r["invariant"]] = v
    return {"steps": sum(r["steps"] for r in results), "sequences": sum(r["sequences"] for r in results),
            "invariants": list(invariants), "seeds": seeds,
            "violations": [worst[n] for n in invariants if n in worst]}
