"""Per-channel EMG signal quality, judged against the user's own EMG (integer maths).

Every window, `Quality.check(buf, base, clipped)` measures each channel's raw
window (ring layout of `device.ringbuf`: counts - adc_min) with `measure` and
compares the figures with the user's limits, which `trainer.quality` chooses
on the training recording and the weights module carries (QUALITY_* fields,
validated by `device.model.load_quality`). It returns the first bad channel or
-1 and leaves the reason in `reason` (REASON_* below). Nothing is allocated
per window; every intermediate stays inside +/-2**30 (bounds below).

Most figures are taken over the newest hop (the window's last H samples):
every sample is judged once, and a fault that starts anywhere in one window
fills the newest hop of the next one, so any fault the figures see in one
full hop is caught within 2 windows of its start.

Figures per channel c at stats[c*NSTAT + S_*] (N window, H hop, d = x - m with
m the window's floor mean, g[i] = |x[i] - x[i-1]|):
  S_DIFF   sum of g over the newest hop (counts): below the user's limit =
           contact lost to the noise floor (lift-off, stuck, flat)
  S_RUN    longest flat run in the window (samples): above the limit = a
           dropout (the signal sits at one level). A run continues while
           |x[i] - r| <= FLAT_STEP, r its reference: the run's first sample
           (P_RUN_REF 1, RUN_REF_FIRST: weights with QUALITY_RUN_REF = 1) or
           the previous sample (0, RUN_REF_PREV: older weights, a run of
           steps g <= FLAT_STEP). A lost electrode's +/-1 LSB noise stays
           within 2 counts of any of its samples either way, but a quiet
           channel's slow wander only passes the previous-sample test: at a
           low front-end gain its small steps chain into long runs, while it
           leaves the first sample's band as fast as at a high gain
  S_MAINS  notch residual of the newest hop, Q8 ratio: min over 50 and 60 Hz
           of sum |d[i+1] + d[i-1] - K_f d[i]| * 32 // (S_DIFF // 8 + 1), with
           K_f = 2 cos(2 pi f / fs) in Q12. A steady 50 or 60 Hz tone satisfies
           that recurrence, so its residual is ~0 (only ADC noise is left);
           EMG, broadband, keeps most of it. Mains-dominated = below the
           user's limit while S_DIFF is above the user's rest level (at rest a
           small residual mains pickup may dominate harmlessly)
  S_ABS    sum of |d| over the window (counts)
  S_MEAN   mean of the newest hop, Q4 counts
  S_STEP   |S_MEAN - baseline| (Q4 counts), baseline = slow mean of the
           previous hops (EMA, 1/2**BASE_SHIFT per window)
  S_DRIFT  |baseline - the user's trained level| (Q4 counts)
  S_STEP_R S_STEP per mean g of the newest hop, Q4 ratio:
           (S_STEP << 4) // (mean g in Q4 + 16)
  S_TREND  least-squares slope of the newest hop (hn samples), counts per
           hop (signed): 6 t // (hn^2 - 1) with t = sum (2j - hn + 1) x_j =
           2 sum j x_j - (hn - 1) sum x_j (magnitude divided, sign kept)
  S_TREND_R |S_TREND| per mean g, Q4 ratio like S_STEP_R
  S_WTREND least-squares slope of the whole window, counts per window
           (signed): (6 tw // (N^2 - 1)) << k, tw = 2 sum j y_j - (N - 1) sum y_j
           over j = 0..N-1, y = x >> k, k = `window_shift(N, span)` (0 for the
           12-bit boards; 1 for 16-bit spans at N = 128) (magnitude divided, sign kept)
  S_WTREND_R |S_WTREND| per mean g of the newest hop, Q4 ratio
A step or a motion-artefact burst (both low-frequency excursions of the hop
mean) must be large in counts AND large against the
hop's own activity: the count limit comes from the user's quiet windows (where
wander and small artefacts give large ratios), the ratio limit from the
active ones (where EMG moves the hop mean by many counts, but never by many
times its own mean step), so no training window trips both. A drift is a level far from the
trained one (S_DRIFT) or a ramp (S_TREND and S_TREND_R, the same two-limit
rule as the step): a ramp shows its whole slope in the first hop it fills,
where the hop mean has moved only half a hop's rise. On a quiet channel one
hop's noise slope can be larger than a slow ramp's (it shrinks as hn**-1.5),
so the slope over the whole window (S_WTREND and S_WTREND_R, the same
two-limit rule, fitted the same way) catches the ramp when only a hop and a
few samples of the window hold it; it names a drift only when the newest
hop slopes the same way (a ramp keeps its direction; a bump that turns back
within the window is not a drift).

Reasons, checked in this order (the first that fires names the fault):
REASON_RAIL (CLIP_MAX_PCT % of the window at a rail, hand_config),
REASON_CONTACT, REASON_DROPOUT, REASON_MAINS, REASON_STEP (step or motion
burst), REASON_DRIFT. (A spread-of-the-hop rule for motion bursts was tried
and dropped: it fired on the isolated spikes of real dry-electrode data, and
the bursts it was for already trip REASON_STEP.) Without QUALITY_* limits (a stand-in model or older
weights) only the rail and hand_config's FLAT_MAD_Q4 rules apply.

Bounds (checked at load, `device.model.load_quality`): span <= 65535, H <= N
<= 1024, 16 * H * span < 2**30, 2 * H * H * span < 2**30 and
2 * N * N * (span >> k) < 2**30: S_DIFF,
|residual| sums <= 4 * H * span < 2**28 (<< 5 only below 2**24, else a coarser
divide), S_ABS <= N * span. Trend (hn = samples of the newest hop <= H, j =
0..hn-1 its sample index, 0 <= x_j <= span): sj = sum j x_j <= span hn (hn-1) / 2,
so 2 sj < hn^2 span and (hn - 1) hs <= (hn - 1) hn span, both < 2**29;
t = 2 sj - (hn - 1) hs = sum (2j - hn + 1) x_j, whose positive coefficients sum
to <= hn^2 / 4, so |t| <= hn^2 span / 4 and 6 |t| <= 1.5 hn^2 span < 2**30.
|S_TREND| <= 6 |t| / (hn^2 - 1) <= 2 span (hn >= 2), S_TREND_R <= 32 span.
Window trend (k chosen so that 2 * N * N * sy < 2**30 with sy = span >> k,
re-checked at load): the same argument with hn = N, j = 0..N-1, 0 <= y_j <= sy
and their sum <= N sy: 2 sum j y_j < N^2 sy and (N - 1) sum y < N^2 sy, both
< 2**29; |tw| <= N^2 sy / 4, so 6 |tw| <= 1.5 N^2 sy < 2**30; the quotient is
<= 2 sy, so |S_WTREND| <= 2 sy << k <= 2 span, S_WTREND_R <= 32 span.
"""

from array import array
import math

try:
    from micropython import const
except ImportError:      # CPython
    def const(x):
        return x

REASON_OK = const(0)
REASON_RAIL = const(1)
REASON_CONTACT = const(2)
REASON_DROPOUT = const(3)
REASON_MAINS = const(4)
REASON_STEP = const(5)  # baseline step or motion-artefact burst (low-frequency excursion)
REASON_DRIFT = const(6)
REASON_NAMES = ("ok", "rail", "contact", "dropout", "mains", "step", "drift")
# (device.safety.plausible_layout continues the REASON_* codes on the same STATE byte, 7..12, and
# names them all in its REASON_NAMES)

S_DIFF = const(0)
S_RUN = const(1)
S_MAINS = const(2)
S_ABS = const(3)
S_MEAN = const(4)
S_STEP = const(5)
S_DRIFT = const(6)
S_STEP_R = const(7)
S_TREND = const(8)
S_TREND_R = const(9)
S_WTREND = const(10)
S_WTREND_R = const(11)
NSTAT = const(12)
STAT_NAMES = ("diff", "run", "mains", "abs", "mean", "step", "drift", "step_r", "trend", "trend_r",
              "wtrend", "wtrend_r")

MAINS_HZ = (50, 60)     # mains frequencies checked (Hz)
K_Q = const(12)  # notch coefficients in Q12
FLAT_STEP = const(2)  # within this (counts) of its reference a flat run goes on (+/-1 LSB noise stays flat)
RUN_REF_PREV = const(0)   # S_RUN's reference: the previous sample (weights without QUALITY_RUN_REF)
RUN_REF_FIRST = const(1)  # ... the run's first sample (QUALITY_RUN_REF = 1, what trainer.quality fits)
BASE_SHIFT = const(3)  # baseline EMA weight 1/8 per window

# parameter slots of `measure`'s p (array('i'))
P_N = const(0)
P_STRIDE = const(1)
P_CH = const(2)
P_HOP = const(3)
P_K50 = const(4)
P_K60 = const(5)
P_TDEN = const(6)  # hn * hn - 1 (>= 1), hn = samples in the newest hop
P_WDEN = const(7)  # N * N - 1, the whole window's trend denominator
P_WSHIFT = const(8)  # window trend on x >> this (`window_shift`: 0 for spans up to 32767 at N = 128)
P_RUN_REF = const(9)  # S_RUN's reference: RUN_REF_PREV or RUN_REF_FIRST
P_SIZE = const(10)  # slots of `measure`'s p (array('i'))
J_CH = const(0)         # channels
J_HN = const(1)         # samples in the newest hop
J_CLIP = const(2)       # rail samples per window that make REASON_RAIL
J_FLAT = const(3)       # legacy flat rule: sum |d| below this (no QUALITY_* limits)
J_FRESH = const(4)      # 1: the baseline starts at this window's hop means
J_LIM = const(5)        # 1: `lim` holds the user's limits (else the legacy rules)
J_REASON = const(6)     # out: the first bad channel's REASON_*
J_SIZE = const(7)

# per-channel limits in Quality.lim[c*NLIM + L_*] (the QUALITY_* fields)
L_DIFF_MIN = const(0)  # S_DIFF below: contact lost
L_RUN_MAX = const(1)  # S_RUN above: dropout
L_MAINS_Q8 = const(2)  # S_MAINS below (with S_DIFF above L_MAINS_DIFF): mains
L_MAINS_DIFF = const(3)
L_STEP_Q4 = const(4)  # S_STEP above (Q4 counts) and ...
L_STEP_R_Q4 = const(5)  # ... S_STEP_R above: baseline step or motion burst
L_LEVEL_Q4 = const(6)  # the user's baseline (Q4 counts) ...
L_DRIFT_Q4 = const(7)  # ... S_DRIFT above: drift
L_TREND = const(8)  # |S_TREND| above (counts per hop) and ...
L_TREND_R_Q4 = const(9)  # ... S_TREND_R above: drift (a ramp, seen within one hop)
L_WTREND = const(10)  # |S_WTREND| above (counts per window) and ...
L_WTREND_R_Q4 = const(11)  # ... S_WTREND_R above: drift (a ramp, seen over the window)
NLIM = const(12)  #: weights-module field of each limit, in L_* order (one value per channel each)
LIMIT_FIELDS = ("QUALITY_DIFF_MIN", "QUALITY_RUN_MAX", "QUALITY_MAINS_Q8", "QUALITY_MAINS_DIFF",
                "QUALITY_STEP_Q4", "QUALITY_STEP_R_Q4", "QUALITY_LEVEL_Q4", "QUALITY_DRIFT_Q4",
                "QUALITY_TREND", "QUALITY_TREND_R_Q4", "QUALITY_WTREND", "QUALITY_WTREND_R_Q4")


def notch_k(f, fs):
    """2 cos(2 pi f / fs) in Q12 (the tone recurrence's coefficient)."""
    return int(math.floor((1 << K_Q) * 2 * math.cos(2 * math.pi * f / fs) + 0.5))


def window_shift(n, span):
    """Smallest k with 2 * n * n * (span >> k) < 2**30 (the window trend's bound)."""
    k = 0
    while 2 * n * n * (span >> k) >= 1 << 30:
        k += 1
    return k


class Quality:
    """Signal-quality check of one model's windows (see the module doc).

    `model`: a `device.model.Model` (its `quality` per-channel
    limits, or None); `cfg`: hand_config (CLIP_MAX_PCT, FLAT_MAD_Q4).
    After `check`: `channel` (first bad channel or -1), `reason`, `stats`."""

    def __init__(self, model, cfg, measure_fn=None, judge_fn=None):
        # measure_fn / judge_fn: `measure` / `judge` implementations (default: the
        # fastest, IMPLS[DEFAULT] / JUDGE_IMPLS[JUDGE_DEFAULT])
        ch = model.channels
        n = model.window
        self.channels = ch
        self.p = array("i", bytes(4 * P_SIZE))
        self.p[P_N] = n
        self.p[P_CH] = ch
        self.p[P_HOP] = model.hop
        self.p[P_K50] = notch_k(MAINS_HZ[0], model.fs)
        self.p[P_K60] = notch_k(MAINS_HZ[1], model.fs)
        self.hop_n = model.hop if model.hop < n - 1 else n - 2
        self.p[P_TDEN] = self.hop_n * self.hop_n - 1 if self.hop_n > 1 else 1
        self.p[P_WDEN] = n * n - 1
        self.p[P_WSHIFT] = window_shift(n, model.adc_max - model.adc_min)
        self.p[P_RUN_REF] = getattr(model, "quality_run_ref", RUN_REF_PREV)
        self.stats = array("i", bytes(4 * NSTAT * ch))
        self.clip_max = (n * cfg.CLIP_MAX_PCT + 99) // 100
        # legacy flat rule (no QUALITY_* limits): window MAD below FLAT_MAD_Q4
        self.flat_sum = (n * cfg.FLAT_MAD_Q4 + 15) // 16
        q = getattr(model, "quality", None)
        # the loader's array itself (`device.model.load_quality`), else a copy
        self.lim = q if q is None or isinstance(q, array) else array("i", q)
        self.baseline = array("i", bytes(4 * ch))
        self._measure = IMPLS[DEFAULT] if measure_fn is None else measure_fn
        self._judge = JUDGE_IMPLS[JUDGE_DEFAULT] if judge_fn is None else judge_fn
        self._lim = self.lim if q is not None else array("i", bytes(4 * NLIM * ch))
        self.jp = array("i", bytes(4 * J_SIZE))
        self.jp[J_CH] = ch
        self.jp[J_HN] = self.hop_n
        self.jp[J_CLIP] = self.clip_max
        self.jp[J_FLAT] = self.flat_sum
        self.jp[J_LIM] = 0 if q is None else 1
        self.channel = -1
        self.reason = REASON_OK
        self._fresh = True

    def reset(self):
        """Forget the baseline (after the ring was cleared)."""
        self._fresh = True

    def check(self, buf, base, clipped):
        """First bad channel of the window at `base` (-1: all clean); sets
        `channel` and `reason`. `clipped`: per-channel samples at a rail."""
        p = self.p
        p[P_STRIDE] = len(buf) // self.channels
        st = self.stats
        self._measure(buf, base, p, st)
        jp = self.jp
        jp[J_FRESH] = 1 if self._fresh else 0
        self._fresh = False
        bad = self._judge(st, self.baseline, self._lim, clipped, jp)
        self.channel = bad
        self.reason = jp[J_REASON]
        return bad


#: the `measure` / `judge` this port runs (viper twins where MicroPython has viper, the asm
#: measure on ARM, `quality_ref`'s Python only as the default); `measure_impls` adds the rest
IMPLS, JUDGE_IMPLS = {}, {}
DEFAULT = JUDGE_DEFAULT = "python"
try:
    from device.safety.quality_viper import judge as _judge_viper
except (ImportError, SyntaxError):
    _judge_viper = None
else:
    JUDGE_IMPLS["viper"] = _judge_viper
    JUDGE_DEFAULT = "viper"
try:        # ARM ports with inline Thumb (device/safety/quality_asm.py)
    from device.safety.quality_asm import measure as _measure_asm
except (ImportError, SyntaxError, AttributeError):
    if _judge_viper is not None:
        from device.safety.quality_measure_viper import measure as _measure_viper
        IMPLS["viper"] = _measure_viper
        DEFAULT = "viper"
else:
    IMPLS["asm"] = _measure_asm
    DEFAULT = "asm"
if DEFAULT == "python" or JUDGE_DEFAULT == "python":
    from device.safety.quality_ref import judge as _judge_ref, measure as _measure_ref
    IMPLS["python"] = _measure_ref
    JUDGE_IMPLS["python"] = _judge_ref


def measure_impls():
    """Every `measure` this port has, {name: function}: IMPLS plus the Python definition
    and, on ARM, the viper twin (imported now: a board never compiles what it does not run)."""
    if "python" not in IMPLS:
        from device.safety.quality_ref import measure as m
        IMPLS["python"] = m
    if _judge_viper is not None and "viper" not in IMPLS:
        from device.safety.quality_measure_viper import measure as m
        IMPLS["viper"] = m
    return IMPLS


def judge_impls():
    """Every `judge` this port has, {name: function}: JUDGE_IMPLS plus the Python definition."""
    if "python" not in JUDGE_IMPLS:
        from device.safety.quality_ref import judge as j
        JUDGE_IMPLS["python"] = j
    return JUDGE_IMPLS
