"""Electrode faults injected into the simulated EMG (scenario option `--fault`).

    spec = "TYPE:chN@T+D", e.g. "liftoff-mains50:ch1@3.0s+1.3s" (T start, D
    duration, seconds; the "s" is optional)

Types (counts on the board's 12-bit scale, mid = (adc_min + adc_max + 1) // 2):
  liftoff          electrode off: mid-scale with +/-1 LSB ADC noise
  flat             electrode off, exactly flat at mid-scale
  liftoff-mains50  electrode off with 50 Hz pickup at 25 % of full scale (no clipping)
  liftoff-mains60  the same at 60 Hz
  offset600        DC offset step of +600 counts on top of the signal
  offset1500       DC offset step of +1500 counts (clipped at the rail)
  dropout          intermittent contact: 50-200 ms dropouts to mid-scale (+/-1 LSB)
                   separated by 50-150 ms of contact, the first at T
  drift            baseline ramp of 4000 counts/s on top of the signal (clipped)
  motion           motion-artefact burst: 1000-count, 4 Hz damped oscillation
                   (tau 0.4 s) on top of the signal, re-struck every 0.4 s (clipped)
  rail             stuck at the top rail (saturated)
The signal changes of issue 23 (those marked "all" ignore the channel):
  mains-rise       50 Hz pickup growing linearly from 0 to MAINS_RISE_COUNTS
                   amplitude over the fault (electrode impedance rising)
  gain2            all: the front-end gain doubled (x2 about mid-scale, clipped)
  gain-drift       all: the gain drifting from x1 to x2 over the fault
  cocontract2      all: the user's rest EMG x2 (light co-contraction: every
                   sample of a rest gesture, as the subject makes it, x2 about mid)
  cocontract3      all: the same x3
  bitflip5         5 % of the samples (a seeded choice) with one of the 12 ADC
                   bits flipped (each bit equally likely)
  swap             the leads of chN and ch(N+1) swapped (each reads the other's signal)
  short            chN shorted to ch(N+1): chN reads ch(N+1)'s signal plus
                   +/-1 LSB of its own amplifier noise
  stuck-noisy      the ADC stuck at STUCK_COUNTS with +/-3 LSB noise
  rotate           all: the armband rotated by one electrode towards the next
                   site. Simple model of neighbouring sites: the simulated
                   channels sit at SITES of SITES_AROUND electrodes around the
                   forearm (the 3DC sites 0, 3, 7 of 10); one electrode further,
                   channel i reads (1 - f_i) x_i + f_i x_(i+1), f_i = 1 / (the
                   electrodes from site i to the next), i.e. a linear
                   interpolation between neighbouring simulated sites

`FaultyEMG(src, faults, seed)` wraps any EMG source (`read(n)` -> int [n, C])
and applies them by sample index, so block sizes never change a sample.
"""

import re

import numpy as np

ELECTRODE_TYPES = ("liftoff", "flat", "liftoff-mains50", "liftoff-mains60", "offset600", "offset1500",
                   "dropout", "drift", "motion", "rail")
#: the signal changes of issue 23's table (benchmarks/signal_faults.py runs them on five subjects)
CHANGE_TYPES = ("mains-rise", "gain2", "gain-drift", "cocontract2", "cocontract3", "bitflip5", "swap",
                "short", "stuck-noisy", "rotate")
TYPES = ELECTRODE_TYPES + CHANGE_TYPES
ALL_CHANNELS = ("gain2", "gain-drift", "cocontract2", "cocontract3", "rotate")   # the channel is ignored
MAINS_RISE_COUNTS = 100     # mains-rise: final 50 Hz amplitude (counts)
STUCK_COUNTS = 2100         # stuck-noisy: the level (counts) ...
STUCK_NOISE = 3             # ... and its noise (+/- LSB, uniform)
BITFLIP_FRACTION = 0.05     # bitflip5: share of the samples with a flipped bit
ADC_BITS = 12
SITES = (0, 3, 7)           # rotate: electrode positions of the simulated channels ...
SITES_AROUND = 10           # ... of this many around the forearm (3DC)
REST = 0                    # class index of rest (cocontract*)
_SPEC = re.compile(r"^([a-z0-9-]+):ch(\d+)@([0-9.]+)s?\+([0-9.]+)s?$")


class Fault:
    """One fault: `kind` on `channel` from `start_s` for `seconds`."""

    def __init__(self, kind, channel, start_s, seconds):
        if kind not in TYPES:
            raise ValueError("unknown fault type %r (known: %s)" % (kind, ", ".join(TYPES)))
        if not (start_s >= 0 and seconds > 0):
            raise ValueError("fault %s: start must be >= 0 s and duration > 0 s" % kind)
        self.kind, self.channel, self.start_s, self.seconds = kind, int(channel), float(start_s), float(seconds)

    @classmethod
    def parse(cls, spec):
        m = _SPEC.match(spec.strip())
        if not m:
            raise ValueError("--fault %r: expected TYPE:chN@T+D, e.g. liftoff-mains50:ch1@3.0s+1.3s" % spec)
        return cls(m.group(1), int(m.group(2)), float(m.group(3)), float(m.group(4)))

    @property
    def spec(self):
        return "%s:ch%d@%gs+%gs" % (self.kind, self.channel, self.start_s, self.seconds)

    def as_dict(self):
        return {"fault": self.kind, "channel": self.channel, "start_s": self.start_s,
                "seconds": self.seconds, "spec": self.spec}


class FaultyEMG:
    """EMG source `src` with `faults` applied (same interface as the source)."""

    def __init__(self, src, faults, seed=0):
        self.src = src
        self.faults = list(faults)
        for f in self.faults:
            if not 0 <= f.channel < src.channels:
                raise ValueError("fault %s: channel %d outside 0..%d" % (f.spec, f.channel, src.channels - 1))
        self.seed = int(seed)
        self.t = 0

    def __getattr__(self, name):          # fs, channels, adc_min, gesture, ...
        return getattr(self.src, name)

    def set_gesture(self, name):
        self.src.set_gesture(name)

    def _noise(self, f, idx):
        # +/-1 LSB, a function of (seed, fault, sample) only
        h = (idx * 2654435761 + (self.seed + 1) * 40503 + f.channel * 977) & 0xFFFFFFFF
        return ((h >> 13) % 3) - 1

    def _dropped(self, f, rel_s):
        # intermittent contact: deterministic 50-200 ms off, 50-150 ms on
        rng = np.random.default_rng((self.seed, f.channel, 7))
        off = np.zeros(len(rel_s), dtype=bool)
        t = 0.0
        while t < f.seconds:
            d = rng.uniform(0.05, 0.2)
            off |= (rel_s >= t) & (rel_s < t + d)
            t += d + rng.uniform(0.05, 0.15)
        return off

    def _rest_mask(self, idx):
        # samples whose gesture (as the subject makes it) is rest
        tr = getattr(self.src, "transitions", None)
        if not tr:
            return np.ones(len(idx), dtype=bool)
        at = np.array([t for t, _ in tr])
        g = np.array([c for _, c in tr])
        k = np.searchsorted(at, idx, side="right") - 1
        return g[np.maximum(k, 0)] == REST

    def _hash(self, f, idx, salt):
        return ((idx * 2654435761 + (self.seed + 1) * 40503 + f.channel * 977 + salt * 7919) & 0xFFFFFFFF) >> 7

    def read(self, n):
        x = np.array(self.src.read(n), dtype=np.int64)
        raw = x.copy()          # the electrodes' signals before any fault (swap, short, rotate read these)
        fs = self.src.fs
        idx = np.arange(self.t, self.t + n)
        self.t += n
        lo, hi = self.src.adc_min, self.src.adc_max
        mid = (lo + hi + 1) // 2
        for f in self.faults:
            a, b = int(round(f.start_s * fs)), int(round((f.start_s + f.seconds) * fs))
            on = (idx >= a) & (idx < b)
            if not on.any():
                continue
            i = idx[on]
            rel = (i - a) / fs
            c = f.channel
            k = f.kind
            if k == "liftoff":
                v = mid + self._noise(f, i)
            elif k == "flat":
                v = np.full(len(i), mid)
            elif k.startswith("liftoff-mains"):
                hz = 50.0 if k.endswith("50") else 60.0
                v = mid + np.round(0.25 * (hi - lo) * np.sin(2 * np.pi * hz * i / fs + 0.7)) + self._noise(f, i)
            elif k.startswith("offset"):
                v = x[on, c] + int(k[len("offset"):])
            elif k == "dropout":
                v = np.where(self._dropped(f, rel), mid + self._noise(f, i), x[on, c])
            elif k == "drift":
                v = x[on, c] + np.round(4000.0 * rel)
            elif k == "motion":
                ph = rel % 0.4
                v = x[on, c] + np.round(1000.0 * np.sin(2 * np.pi * 4.0 * ph) * np.exp(-ph / 0.4))
            elif k == "rail":
                v = np.full(len(i), hi)
            elif k in CHANGE_TYPES:
                self._change(f, x, raw, on, i, rel, mid, lo, hi, fs)
                continue
            x[on, c] = np.clip(v, lo, hi)
        return x.astype(np.int32)


    def _change(self, f, x, raw, on, i, rel, mid, lo, hi, fs):
        k, c, C = f.kind, f.channel, x.shape[1]
        nxt = (c + 1) % C
        if k == "mains-rise":
            amp = MAINS_RISE_COUNTS * rel / f.seconds
            v = x[on, c] + np.round(amp * np.sin(2 * np.pi * 50.0 * i / fs + 0.3))
            x[on, c] = np.clip(v, lo, hi)
        elif k in ("gain2", "gain-drift"):
            g = np.full(len(i), 2.0) if k == "gain2" else 1.0 + rel / f.seconds
            x[on, :] = np.clip(np.round(mid + (x[on, :] - mid) * g[:, None]), lo, hi)
        elif k.startswith("cocontract"):
            g = float(k[len("cocontract"):])
            r = self._rest_mask(i)
            sel = np.flatnonzero(on)[r]
            x[sel, :] = np.clip(np.round(mid + (x[sel, :] - mid) * g), lo, hi)
        elif k == "bitflip5":
            h = self._hash(f, i, 1)
            hit = (h % 10000) < int(round(BITFLIP_FRACTION * 10000))
            bit = (self._hash(f, i, 2) % ADC_BITS).astype(np.int64)
            v = x[on, c] - lo
            v = np.where(hit, v ^ (1 << bit), v)
            x[on, c] = np.clip(v + lo, lo, hi)
        elif k == "swap":
            x[on, c], x[on, nxt] = raw[on, nxt], raw[on, c]
        elif k == "short":
            x[on, c] = np.clip(raw[on, nxt] + self._noise(f, i), lo, hi)
        elif k == "stuck-noisy":
            x[on, c] = STUCK_COUNTS + (self._hash(f, i, 3) % (2 * STUCK_NOISE + 1)) - STUCK_NOISE
        elif k == "rotate":
            out = raw[on, :].astype(np.float64)
            for ch in range(C):
                s0 = SITES[ch % len(SITES)]
                s1 = SITES[(ch + 1) % len(SITES)] + (SITES_AROUND if ch + 1 >= len(SITES) else 0)
                fr = 1.0 / max(1, s1 - s0)
                out[:, ch] = (1 - fr) * raw[on, ch] + fr * raw[on, (ch + 1) % C]
            x[on, :] = np.clip(np.round(out), lo, hi)


def apply(world, specs, seed=0):
    """Wrap `world`'s EMG source with the faults of `specs` (strings or Faults);
    returns the Fault list."""
    faults = [s if isinstance(s, Fault) else Fault.parse(s) for s in specs]
    if faults:
        world.emg = FaultyEMG(world.emg, faults, seed=seed)
    return faults


def detection(faults, log, fs, hop):
    """Per fault: windows from its start to the first hold window (1 = the
    first window whose newest hop holds the start), or None; plus the reason
    logged then. `log` rows: (t sample, hold, bad_channel, bad_reason)."""
    out = []
    for f in faults:
        a = int(round(f.start_s * fs))
        b = int(round((f.start_s + f.seconds) * fs))
        k = 0
        hit = None
        for t, hold, ch, why in log:
            if t <= a:
                continue
            if t - hop > b:
                break
            k += 1
            if hold:
                hit = (k, ch, why)
                break
        d = f.as_dict()
        d["windows_to_hold"] = None if hit is None else hit[0]
        d["bad_channel"] = None if hit is None else hit[1]
        d["reason"] = None if hit is None else hit[2]
        out.append(d)
    return out
