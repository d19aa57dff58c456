"""Per-channel EMG signal quality, judged against the user's own EMG (integer maths).

Every window, `Quality.check(buf, base, clipped)` measures each channel's raw
window (the ring layout of `device.ringbuf`, counts - adc_min) with `measure`
and compares the figures with the user's limits, which `trainer.quality`
chooses on the training recording and the weights module carries (QUALITY_*
fields, validated by `device.model.load_quality`). It returns the first bad
channel or -1 and leaves the reason in `reason` (REASON_* below). Nothing is
allocated per window; every intermediate stays inside +/-2**30.

Figures per channel c at stats[c*NSTAT + S_*] (N = window, H = hop; the newest
hop is the window's last H samples, so every sample is judged once, and a
fault that starts anywhere in one window fills the newest hop of the next one:
that is why any fault is caught within 2 windows):
  S_DIFF   sum of |x[i] - x[i-1]| over the newest hop (counts): below the
           user's limit = contact lost to the noise floor (lift-off, stuck)
  S_RUN    longest run of steps |x[i] - x[i-1]| <= FLAT_STEP in the window
           (samples): above the limit = a dropout (signal stuck at one level)
  S_MAINS  max over 50 and 60 Hz of (|I| + |Q|) // sum(|d|) in Q8, I/Q the
           window's projection (d = x - mean, >> dshift) on Q8 cos/sin tables:
           a pure sine gives ~201, broadband EMG ~10-60; mains-dominated when
           above the limit and sum(|d|) (S_ABS) above the user's rest level
  S_ABS    sum of |x - mean| over the window (counts)
  S_RANGE  max - min over the newest hop (counts): a motion-artefact burst
  S_MEAN   mean of the newest hop, Q4 counts
  S_STEP   |S_MEAN - baseline| (Q4 counts), baseline = the slow mean of the
           previous hops (EMA, 1/2**BASE_SHIFT per window): a baseline step
  S_DRIFT  |baseline - the user's trained level| (Q4 counts): baseline drift

Reasons (checked in this order; the first that fires names the fault):
REASON_RAIL saturated (CLIP_MAX_PCT % of the window at a rail, kept from
hand_config), REASON_CONTACT, REASON_DROPOUT, REASON_MAINS, REASON_STEP,
REASON_MOTION, REASON_DRIFT. Without QUALITY_* limits (a stand-in model)
only the rail and hand_config's FLAT_MAD_Q4 rules apply (REASON_CONTACT).
"""

from array import array
import math

REASON_OK = 0
REASON_RAIL = 1
REASON_CONTACT = 2
REASON_DROPOUT = 3
REASON_MAINS = 4
REASON_STEP = 5
REASON_MOTION = 6
REASON_DRIFT = 7
REASON_NAMES = ("ok", "rail", "contact", "dropout", "mains", "step", "motion", "drift")

S_DIFF = 0
S_RUN = 1
S_MAINS = 2
S_ABS = 3
S_RANGE = 4
S_MEAN = 5
S_STEP = 6
S_DRIFT = 7
S_COH = 8
S_I50 = 9
S_Q50 = 10
S_I60 = 11
S_Q60 = 12
NSTAT = 13
STAT_NAMES = ("diff", "run", "mains", "abs", "range", "mean", "step", "drift", "coh",
              "i50", "q50", "i60", "q60")

MAINS_HZ = (50, 60)     # mains frequencies checked (Hz)
TAB_Q = 8               # cos/sin tables in Q8 (256 = 1.0)
FLAT_STEP = 2           # |x[i] - x[i-1]| <= this (counts) continues a flat run
BASE_SHIFT = 3          # baseline EMA weight 1/8 per window

# parameter slots of `measure`'s p (array('i'))
P_N = 0
P_STRIDE = 1
P_CH = 2
P_HOP = 3
P_DSHIFT = 4
P_QSHIFT = 5
P_SIZE = 6

# per-channel limits in Quality.lim[c*NLIM + L_*] (the QUALITY_* fields)
L_DIFF_MIN = 0
L_RUN_MAX = 1
L_MAINS_Q8 = 2
L_MAINS_ABS = 3
L_STEP_Q4 = 4
L_RANGE_Q4 = 5
L_LEVEL_Q4 = 6
L_DRIFT_Q4 = 7
L_COH_Q4 = 8
NLIM = 9
#: weights-module field of each limit, in L_* order (one value per channel each)
LIMIT_FIELDS = ("QUALITY_DIFF_MIN", "QUALITY_RUN_MAX", "QUALITY_MAINS_Q8", "QUALITY_MAINS_ABS",
                "QUALITY_STEP_Q4", "QUALITY_RANGE_Q4", "QUALITY_LEVEL_Q4", "QUALITY_DRIFT_Q4",
                "QUALITY_COH_Q4")


def dshift(window, span):
    """Smallest right shift of deviations that keeps |I| + |Q| < 2**30:
    2 * window * (span >> s) * 2**TAB_Q < 2**30."""
    s = 0
    while 2 * window * ((span >> s) + 1) * (1 << TAB_Q) >= (1 << 30):
        s += 1
    return s


def qshift(window, span):
    """Right shift that brings each projection (|I| < 2**30 >> 1) to 16 bits."""
    return 14


def rotations(hop, fs):
    """array('i'): cos, sin (Q14) of each mains frequency's phase advance per hop."""
    r = array("i", bytes(4 * 2 * len(MAINS_HZ)))
    for k, f in enumerate(MAINS_HZ):
        a = 2 * math.pi * f * hop / fs
        r[2 * k] = int(math.floor(16384 * math.cos(a) + 0.5))
        r[2 * k + 1] = int(math.floor(16384 * math.sin(a) + 0.5))
    return r


def cycles_len(window, fs, f):
    """Longest span <= window holding a whole number of cycles of f Hz at fs
    (samples), e.g. 120 for 50 Hz and 100 for 60 Hz at 2000 or 1000 Hz; 0 if none."""
    a, b = fs, f
    while b:
        a, b = b, a % b
    per = fs // a
    return (window // per) * per


def tables(window, fs):
    """array('h') of 4 * window: cos50, sin50, cos60, sin60 at `fs` Hz in Q8
    over the newest `cycles_len` samples of the window (zero before): whole
    cycles, so the window's mean and the other frequency's image cancel and a
    steady tone's phasor turns by exactly its phase advance per hop."""
    t = array("h", bytes(2 * 4 * window))
    k = 0
    for f in MAINS_HZ:
        span = cycles_len(window, fs, f)
        for fn in (math.cos, math.sin):
            for i in range(window):
                j = i - (window - span)
                if j >= 0:
                    t[k] = int(math.floor((1 << TAB_Q) * fn(2 * math.pi * f * j / fs) + 0.5))
                k += 1
    return t


def measure(buf, base, p, tab, st):
    """Raw figures of each channel's window into st (see the module doc);
    S_STEP and S_DRIFT are left for `Quality` (they need its state)."""
    n = p[P_N]
    h = p[P_HOP]
    ds = p[P_DSHIFT]
    o = 0
    for c in range(p[P_CH]):
        b = base + c * p[P_STRIDE]
        e = b + n
        s = 0
        for i in range(b, e):
            s += buf[i]
        m = s // n
        hb = e - h
        if hb <= b:
            hb = b + 1
        i50 = 0
        q50 = 0
        i60 = 0
        q60 = 0
        ab = 0
        run = 0
        best = 0
        dif = 0
        hs = 0
        lo = 65535
        hi = 0
        prev = buf[b]
        j = 0
        for i in range(b, e):
            x = buf[i]
            d = x - m
            if d < 0:
                ab -= d
            else:
                ab += d
            d >>= ds
            i50 += d * tab[j]
            q50 += d * tab[n + j]
            i60 += d * tab[2 * n + j]
            q60 += d * tab[3 * n + j]
            j += 1
            g = x - prev
            prev = x
            if g < 0:
                g = -g
            if g <= FLAT_STEP:
                run += 1
                if run > best:
                    best = run
            else:
                run = 0
            if i >= hb:
                dif += g
                hs += x
                if x < lo:
                    lo = x
                if x > hi:
                    hi = x
        a50 = (i50 if i50 > 0 else -i50) + (q50 if q50 > 0 else -q50)
        a60 = (i60 if i60 > 0 else -i60) + (q60 if q60 > 0 else -q60)
        den = ab >> ds
        if den < 1:
            den = 1
        if a60 > a50:
            a50 = a60
        qs = p[P_QSHIFT]
        st[o + S_I50] = i50 >> qs
        st[o + S_Q50] = q50 >> qs
        st[o + S_I60] = i60 >> qs
        st[o + S_Q60] = q60 >> qs
        st[o + S_DIFF] = dif
        st[o + S_RUN] = best + 1 if best else 0
        st[o + S_MAINS] = a50 // den
        st[o + S_ABS] = ab
        md = ((dif << 4) // (e - hb)) + 16
        st[o + S_RANGE] = ((hi - lo) << 8) // md
        st[o + S_MEAN] = (hs << 4) // (e - hb)
        o += NSTAT


class Quality:
    """Signal-quality check of one model's windows (see the module doc).

    `model`: a `device.model.Model` (its `quality` tuple of per-channel
    limits, or None); `cfg`: hand_config (CLIP_MAX_PCT, FLAT_MAD_Q4).
    After `check`: `channel` (first bad channel or -1), `reason`, `stats`."""

    def __init__(self, model, cfg, measure_fn=measure):
        ch = model.channels
        n = model.window
        span = model.adc_max - model.adc_min
        self.channels = ch
        self.p = array("i", bytes(4 * P_SIZE))
        self.p[P_N] = n
        self.p[P_CH] = ch
        self.p[P_HOP] = model.hop
        self.p[P_DSHIFT] = dshift(n, span)
        self.p[P_QSHIFT] = qshift(n, span)
        self.tab = tables(n, model.fs)
        self.rot = rotations(model.hop, model.fs)
        self.prev = array("i", bytes(4 * 4 * ch))   # last window's I/Q per frequency
        self.stats = array("i", bytes(4 * NSTAT * ch))
        self.clip_max = (n * cfg.CLIP_MAX_PCT + 99) // 100
        # legacy flat rule (stand-in models without QUALITY_* limits): MAD in Q4
        self.flat_sum = (n * cfg.FLAT_MAD_Q4 + 15) // 16
        q = getattr(model, "quality", None)
        self.lim = None if q is None else array("i", q)
        self.baseline = array("i", bytes(4 * ch))
        self._measure = measure_fn
        self.channel = -1
        self.reason = REASON_OK
        self._fresh = True

    def reset(self):
        """Forget the baseline (after the ring was cleared)."""
        self._fresh = True

    def _coherence(self, st, o, j, fresh):
        # steadiness of the 50/60 Hz phasors: |Z| / |Z - rot(Z_prev)| in Q4
        # (Manhattan norms), the larger of the two frequencies; a steady tone
        # (mains) rotates by exactly the hop's phase, EMG does not
        pv = self.prev
        rot = self.rot
        best = 0
        for f in range(2):
            zi = st[o + S_I50 + 2 * f]
            zq = st[o + S_Q50 + 2 * f]
            c = rot[2 * f]
            s = rot[2 * f + 1]
            pi = pv[j + 2 * f]
            pq = pv[j + 2 * f + 1]
            # the window moved by one hop: table phase 0 now sits hop samples later,
            # so Z = Z_prev * exp(-i*a): I' = I cos a + Q sin a, Q' = Q cos a - I sin a
            ei = zi - ((pi * c + pq * s) >> 14)
            eq = zq - ((pq * c - pi * s) >> 14)
            a = (zi if zi > 0 else -zi) + (zq if zq > 0 else -zq)
            d = (ei if ei > 0 else -ei) + (eq if eq > 0 else -eq)
            pv[j + 2 * f] = zi
            pv[j + 2 * f + 1] = zq
            if fresh:
                continue
            r = (a << 4) // (d + 1)
            if r > best:
                best = r
        return best

    def check(self, buf, base, clipped):
        """First bad channel of the window at `base` (-1: all clean); sets
        `channel` and `reason`. `clipped`: per-channel samples at a rail."""
        p = self.p
        p[P_STRIDE] = len(buf) // self.channels
        st = self.stats
        self._measure(buf, base, p, self.tab, st)
        lim = self.lim
        bl = self.baseline
        fresh = self._fresh
        self._fresh = False
        hn = p[P_HOP] if p[P_HOP] < p[P_N] else p[P_N] - 1
        bad = -1
        why = REASON_OK
        o = 0
        k = 0
        for c in range(self.channels):
            mean = st[o + S_MEAN]
            if fresh:
                bl[c] = mean
            step = mean - bl[c]
            if step < 0:
                step = -step
            md = ((st[o + S_DIFF] << 4) // hn) + 16
            step = (step << 4) // md
            st[o + S_STEP] = step
            bl[c] += (mean - bl[c]) >> BASE_SHIFT
            st[o + S_COH] = self._coherence(st, o, c * 4, fresh)
            r = REASON_OK
            if clipped[c] >= self.clip_max:
                r = REASON_RAIL
            elif lim is None:
                if st[o + S_ABS] < self.flat_sum:
                    r = REASON_CONTACT
            else:
                dr = bl[c] - lim[k + L_LEVEL_Q4]
                if dr < 0:
                    dr = -dr
                st[o + S_DRIFT] = dr
                if st[o + S_DIFF] < lim[k + L_DIFF_MIN]:
                    r = REASON_CONTACT
                elif st[o + S_RUN] > lim[k + L_RUN_MAX]:
                    r = REASON_DROPOUT
                elif (st[o + S_COH] > lim[k + L_COH_Q4] and st[o + S_MAINS] > lim[k + L_MAINS_Q8]
                      and st[o + S_ABS] > lim[k + L_MAINS_ABS]):
                    r = REASON_MAINS
                elif step > lim[k + L_STEP_Q4]:
                    r = REASON_STEP
                elif st[o + S_RANGE] > lim[k + L_RANGE_Q4]:
                    r = REASON_MOTION
                elif dr > lim[k + L_DRIFT_Q4]:
                    r = REASON_DRIFT
            if r != REASON_OK and bad < 0:
                bad = c
                why = r
            o += NSTAT
            k += NLIM
        self.channel = bad
        self.reason = why
        return bad
