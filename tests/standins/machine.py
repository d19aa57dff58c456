"""Stand-in `machine` module for running board HALs under the unix MicroPython.

`configure("rp2")` or `configure("esp32")` picks the chip rules the stand-in
enforces, raising ValueError like (or stricter than) the real port would:
- ADC only on ADC pins (rp2 GP26-29; esp32 ADC1 GPIO32-39);
- PWM duty an int in 0..65535; frequency per rp2 slice never changed by a
  second pin (both channels of a slice share one counter); esp32 at most 8
  LEDC frequencies, no PWM on input-only pins;
- Timer: rp2 virtual only (id -1), esp32 ids 0..3 and `hard=True` rejected;
- SPI: rp2 SPI0/SPI1 pin sets; MCP3208 emulated, CS must be low.
`idle()` fires every running Timer once (one sample period passes on the
simulated clock `ticks_us()`, which the board HALs' sampling bookkeeping
reads; `delay_us(us)` makes the next fire late) with the heap locked, so a
callback that allocates fails the test.
Sources of values: `adc_source(gpio, n)` -> 0..65535, `mcp_source(ch)` -> 0..4095.
"""

import micropython

PROFILE = None
pins = {}          # gpio -> Pin
pwms = {}          # gpio -> PWM
adcs = {}          # gpio -> ADC
timers = []
spis = []
slice_freq = {}
reads = [0]


def _default_adc(gpio, n):
    # deterministic triangle wave around mid-scale, amplitude depends on pin
    k = (n * 7 + gpio * 13) % 64
    a = (k if k < 32 else 64 - k) - 16
    return 32768 + a * (200 + gpio * 10)


def _default_mcp(ch):
    return 0


adc_source = _default_adc
mcp_source = _default_mcp


_now = [0]          # simulated microseconds: a timer fire advances them by its period


def ticks_us():
    """Simulated clock of the sampling IRQ (boards.machine_hal uses it when
    the `machine` module has one): one timer period per fire, `delay_us` for
    a late IRQ; wraps at 2**30 like time.ticks_us."""
    return _now[0]


def delay_us(us):
    """Simulated time passes without a timer fire (IRQs held off)."""
    _now[0] = (_now[0] + us) & ((1 << 30) - 1)


def configure(profile):
    global PROFILE, adc_source, mcp_source
    if profile not in ("rp2", "esp32"):
        raise ValueError("unknown profile %r" % profile)
    PROFILE = profile
    _now[0] = 0
    pins.clear()
    pwms.clear()
    adcs.clear()
    slice_freq.clear()
    del timers[:]
    del spis[:]
    adc_source = _default_adc
    mcp_source = _default_mcp


def _gpio(p):
    return p.id if isinstance(p, Pin) else p


def freq(*a):
    return 125000000


def idle():
    for t in timers:
        if t.running:
            t.fire(1)


def reset():
    raise SystemExit("machine.reset()")


class Pin:
    IN = 0
    OUT = 1
    PULL_UP = 1
    PULL_DOWN = 2

    def __init__(self, id, mode=-1, pull=-1, value=None):
        if PROFILE is None:
            raise RuntimeError("machine stand-in: configure() first")
        if PROFILE == "rp2":
            ok = id == "LED" or (isinstance(id, int) and 0 <= id <= 29)
        else:
            ok = isinstance(id, int) and 0 <= id <= 39 and id not in (20, 24, 28, 29, 30, 31)
        if not ok:
            raise ValueError("invalid pin %r on %s" % (id, PROFILE))
        if PROFILE == "esp32" and mode == Pin.OUT and isinstance(id, int) and id >= 34:
            raise ValueError("GPIO%d is input-only" % id)
        self.id = id
        self.mode = mode
        self.val = 0 if value is None else value
        pins[id] = self

    def __call__(self, v=None):
        return self.value(v)

    def value(self, v=None):
        if v is None:
            return self.val
        self.val = 1 if v else 0


class ADC:
    ATTN_0DB = 0
    ATTN_11DB = 3

    def __init__(self, pin, atten=None):
        g = _gpio(pin)
        if PROFILE == "rp2" and g not in (26, 27, 28, 29):
            raise ValueError("GP%r is not an ADC pin" % (g,))
        if PROFILE == "esp32" and g not in (32, 33, 34, 35, 36, 37, 38, 39):
            raise ValueError("GPIO%r is not an ADC1 pin (ADC2 conflicts with WiFi)" % (g,))
        self.gpio = g
        self.n = 0
        self.attn = atten
        adcs[g] = self

    def atten(self, a):
        if PROFILE != "esp32":
            raise AttributeError("atten")
        self.attn = a

    def read_u16(self):
        v = adc_source(self.gpio, self.n)
        self.n += 1
        if not 0 <= v <= 65535:
            raise ValueError("adc_source gave %r" % v)
        return v


class PWM:
    def __init__(self, pin, freq=0, duty_u16=0):
        g = _gpio(pin)
        if not isinstance(g, int):
            raise ValueError("no PWM on %r" % (g,))
        if PROFILE == "esp32" and g >= 34:
            raise ValueError("GPIO%d is input-only" % g)
        if g in pwms:
            raise ValueError("pin %d already has a PWM" % g)
        self.gpio = g
        self.f = 0
        self.d = 0
        self.dmin = 65536
        self.dmax = -1
        self.writes = 0
        pwms[g] = self
        self.freq(freq)
        self.duty_u16(duty_u16)

    def freq(self, f=None):
        if f is None:
            return self.f
        if not isinstance(f, int) or f <= 0:
            raise ValueError("PWM freq %r" % (f,))
        if PROFILE == "rp2":
            if not 8 <= f <= 62500000:
                raise ValueError("rp2 PWM freq %d out of range" % f)
            s = (self.gpio >> 1) & 7
            if s in slice_freq and slice_freq[s][1] is not self and slice_freq[s][0] != f:
                raise ValueError("GP%d: PWM slice %d already runs at %d Hz, not %d Hz"
                                 % (self.gpio, s, slice_freq[s][0], f))
            slice_freq[s] = (f, self)
        else:
            fs = set(p.f for p in pwms.values() if p is not self and p.f)
            fs.add(f)
            if len(fs) > 8:
                raise ValueError("esp32: out of LEDC timers")
            if not 1 <= f <= 40000000:
                raise ValueError("esp32 PWM freq %d out of range" % f)
        self.f = f

    def duty_u16(self, d=None):
        if d is None:
            return self.d
        if not isinstance(d, int) or not 0 <= d <= 65535:
            raise ValueError("GP%d: duty_u16 %r outside 0..65535" % (self.gpio, d))
        self.d = d
        self.writes += 1
        if d < self.dmin:
            self.dmin = d
        if d > self.dmax:
            self.dmax = d

    def deinit(self):
        self.f = 0


class Timer:
    ONE_SHOT = 0
    PERIODIC = 1

    def __init__(self, id=-1, **kw):
        if PROFILE == "rp2" and id != -1:
            raise ValueError("rp2 has virtual timers only (id -1)")
        if PROFILE == "esp32" and not 0 <= id <= 3:
            raise ValueError("esp32 Timer id %r" % (id,))
        self.id = id
        self.running = False
        self.callback = None
        self.hard = False
        self.fired = 0
        timers.append(self)
        if kw:
            self.init(**kw)

    def init(self, mode=1, freq=-1, period=-1, callback=None, hard=None):
        if PROFILE == "esp32" and hard:
            raise ValueError("hard Timers are not implemented")
        if freq <= 0 and period <= 0:
            raise ValueError("Timer needs freq or period")
        self.mode = mode
        self.f = freq
        self.period = period
        self.callback = callback
        self.hard = bool(hard) if hard is not None else False
        self.running = True

    def deinit(self):
        self.running = False

    def fire(self, n=1):
        cb = self.callback
        p = 1000000 // self.f if self.f > 0 else 1000 * self.period
        for _ in range(n):
            _now[0] = (_now[0] + p) & ((1 << 30) - 1)
            micropython.heap_lock()
            try:
                cb(self)
            finally:
                micropython.heap_unlock()
            self.fired += 1


class SPI:
    _PINS = {0: ((2, 6, 18, 22), (3, 7, 19), (0, 4, 16, 20)),
             1: ((10, 14), (11, 15), (8, 12))}

    def __init__(self, id, baudrate=1000000, polarity=0, phase=0, bits=8, sck=None, mosi=None, miso=None):
        if PROFILE == "rp2":
            if id not in self._PINS:
                raise ValueError("SPI(%r) does not exist" % (id,))
            ok = self._PINS[id]
            for name, p, allowed in (("sck", sck, ok[0]), ("mosi", mosi, ok[1]), ("miso", miso, ok[2])):
                if _gpio(p) not in allowed:
                    raise ValueError("SPI%d %s cannot be GP%r" % (id, name, _gpio(p)))
        if not 10000 <= baudrate <= 2000000:
            raise ValueError("MCP3208 at 2.7-3.3 V needs baudrate <= 1-2 MHz, got %r" % (baudrate,))
        self.id = id
        self.cs = None
        self.transfers = 0
        spis.append(self)

    def write_readinto(self, tx, rx):
        if len(tx) != 3 or len(rx) != 3:
            raise ValueError("MCP3208 transfer is 3 bytes")
        cs = pins.get(cs_pin)
        if cs is None or cs.mode != Pin.OUT or cs.val != 0:
            raise ValueError("SPI transfer with CS GP%r high" % (cs_pin,))
        if tx[0] & 0xF8 or not tx[0] & 0x04 or not tx[0] & 0x02:
            raise ValueError("not an MCP3208 single-ended start: %r" % tx[0])
        ch = ((tx[0] & 1) << 2) | (tx[1] >> 6)
        v = mcp_source(ch)
        if not 0 <= v <= 4095:
            raise ValueError("mcp_source gave %r" % v)
        rx[0] = 0xFF
        rx[1] = 0xE0 | (v >> 8)      # null bit + undefined high bits set
        rx[2] = v & 0xFF
        self.transfers += 1


cs_pin = 17


wdts = []


class WDT:
    """Hardware watchdog stand-in: timeout within the port's range, counts feeds."""

    def __init__(self, id=0, timeout=5000):
        top = 8388 if PROFILE == "rp2" else 1 << 20
        if not 1 <= timeout <= top:
            raise ValueError("WDT timeout %r ms outside 1..%d" % (timeout, top))
        self.timeout = timeout
        self.feeds = 0
        wdts.append(self)

    def feed(self):
        self.feeds += 1
