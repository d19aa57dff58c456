"""Plausibility check: the hand moves only on windows like the user's training data
(integer maths). The rules, units and bounds are in the comment below (a comment,
not this docstring: a board compiling device/ from .py lexes a docstring into one
heap block, comments cost nothing)."""

#
# `Plausible(model)` holds the limits `trainer.plausible` fits on the training
# recording (the weights module's PLAUS_* block, validated by
# `device.model_plausible.load_plausible`). Every window, after the classifier and the
# signal-quality check (`device.safety.quality`), `check(clf, qstats, cls)` returns
# the first implausible channel or -1 and leaves the reason in `reason` (one
# of the REASON_* codes below, which continue `device.safety.quality`'s: the STATE
# frame's signal-reason byte and the monitor carry them unchanged). The App
# treats an implausible window like a bad electrode signal: a signal hold,
# left only after rest windows with a clean, plausible signal. Nothing is
# allocated per window; every intermediate stays inside +/-2**30 (bounds below).
#
# Rules, in this order (per channel first, then channel pairs, then the class):
#   REASON_CEILING  activity (the kernels' per-channel MAD, Q4 counts) above
#                   PLAUS_ACT_MAX_Q4: stronger than anything in training
#                   (gain doubled, a lead picking up a large artefact)
#   REASON_STUCK    activity below PLAUS_ACT_MIN_Q4 (quieter than the user's
#                   quietest rest), or whiteness above PLAUS_WHITE_Q8: the mean
#                   step of the newest hop per the window's MAD, Q8,
#                   (S_DIFF << 12) // (hn * activity + 1) (coarser divide,
#                   S_DIFF // (((hn * activity) >> 12) + 1), from S_DIFF >= 2**18):
#                   EMG is band-limited (the user's training data stay below
#                   about 0.9 x 256 at 2 kHz), an ADC stuck at one level with a
#                   few LSB of noise is white (1.33-1.46 x 256), and the
#                   contact rule's limit lets that noise through
#   REASON_SPIKE    at least SPIKE_MIN samples of the newest hop whose second
#                   difference |x[i] - 2 x[i-1] + x[i-2]| exceeds PLAUS_SPIKE
#                   (counts, above the largest of the training data): more than
#                   one jump larger than any the user's electrodes made within
#                   a hop (bit flips; one jump of size A gives A, 2A, A: at most
#                   3 samples, so a single isolated artefact, as real dry
#                   electrodes make, is let through)
#   REASON_MAINS_ON the quality check's notch residual (S_MAINS, Q8) below
#                   PLAUS_MAINS_Q8 while the activity is at or above
#                   PLAUS_MAINS_ACT_Q4: the window could open the rest gate,
#                   and mains dominates its sample-to-sample steps (judged at
#                   any level, not only above QUALITY_MAINS_DIFF). A 50 Hz tone
#                   is slow at 2 kHz: rest EMG's steps hide a small one whose
#                   amplitude already lifts the activity, and a 64 ms window
#                   cannot tell it from EMG's own 50-80 Hz power (tried:
#                   a projection on 50/60 Hz over the window; EMG alone gave
#                   shares up to a tone's), so a rising pickup is caught only
#                   once it dominates the steps
#   REASON_SHORTED  for a channel pair (a, b): sum |g_a - g_b| over the newest
#                   hop (g = x[i] - x[i-1]) per (S_DIFF_a + S_DIFF_b), Q8,
#                   below PLAUS_SHORT_Q8 of the pair: two channels carry the
#                   same signal (leads shorted); the channel named is b
#   REASON_MISFIT   only for a window the gate lets through as a movement
#                   (`cls` >= 0): the normalised network inputs z (Q12, the
#                   network's own, `model.z16`) are further from class cls
#                   than any training window of that class allowed:
#                   D = sum_i min((min(|z_i - MU_ci|, 32767) * ISD_ci) >> 12, U_CAP)^2
#                   above PLAUS_DIST_MAX[cls] (ISD = 65536 / the class's
#                   standard deviation of z_i, so the term is |z - mu| / sd in
#                   Q4); the channel named is the one of the largest term
#                   (input i belongs to channel i // (n_in // channels)).
#                   Swapped leads, a gain change or co-contraction: a
#                   pattern that fits no class (an armband turned by one
#                   electrode mostly fits another: docs/plausibility.md).
#
# Bounds (checked at load, `device.model_plausible.load_plausible`): the hop figures are
# the quality check's (S_DIFF <= H * span, with 16 * H * span < 2**30, so
# hn * activity <= 16 * H * span < 2**30 and S_DIFF << 12 < 2**30 below 2**18), sums of
# |g_a - g_b| <= 2 * H * span < 2**30 (<< 8 only below 2**22, else a coarser
# divide: (s // ((den >> 8) + 1))), second differences <= 4 * span < 2**18;
# |z - MU| capped at 32767 (Z_CLAMP) and ISD <= 32767, so the product is below
# 32767**2 < 2**30; each term <= U_CAP**2 = 65025, D <= n_in * 65025 < 2**23
# (n_in <= 128); MU is stored offset-binary (MU + MU_OFFSET, 0..65535) so the
# viper twin never loads a signed word.
#
# `device.safety.plausible_ref.scan` is the definition; `device.safety.plausible_viper.scan` its viper twin
# (identical integers, tests/test_plausible.py), which the viper and asm kernel
# families both run (no inline-Thumb twin: the check costs a fraction of the
# features, `benchmarks/mcu_bench.py`).
#


from array import array

try:
    from micropython import const
except ImportError:      # CPython
    def const(x):
        return x

from device.safety import quality as _q

# reasons: device.safety.quality's REASON_* go up to 6; these follow (quality.REASON_NAMES names them all)
from device.safety.plausible_layout import (REASON_CEILING, REASON_MAINS_ON, REASON_MISFIT,  # noqa: E402,F401
                                     REASON_SHORTED, REASON_SPIKE, REASON_STUCK)

SPIKE_MIN = const(4)     # samples over PLAUS_SPIKE in one hop that make REASON_SPIKE (> one jump's 3)
from device.safety.plausible_layout import CHANNEL_FIELDS, MU_OFFSET, U_CAP  # noqa: E402,F401  (named there)
DIFF_CAP = const(32767)  # |z - mu| cap before the multiply

# per-channel limits in lim[c*NPL + PL_*]
PL_ACT_MAX = const(0)
PL_ACT_MIN = const(1)
PL_SPIKE = const(2)
PL_MAINS_Q8 = const(3)
PL_MAINS_ACT = const(4)
PL_WHITE = const(5)
NPL = const(6)

# parameter and result slots of `scan`'s pp (array('i'))
P_CH = const(0)        # channels
P_STRIDE = const(1)    # ring slots between channels
P_N = const(2)         # window (samples)
P_HOP = const(3)       # hop (samples)
P_NIN = const(4)       # network inputs
P_PER = const(5)       # network inputs per channel
P_NOUT = const(6)      # classes
P_CLS = const(7)       # 1 + the class to judge the fit against, 0: none (rest, gated; never a signed word)
P_PAIRS = const(8)     # offset of the pair limits in lim (CH * NPL)
P_CLASSES = const(9)   # offset of the class block in lim (MU, then ISD, then DIST_MAX)
P_REASON = const(10)   # out: REASON_* of the first implausible channel (0: plausible)
P_DIST = const(11)     # out: D of class P_CLS (0 when not judged)
P_SHORT = const(12)    # out: smallest pair ratio (Q8; 256 with one channel)
P_SPIKES = const(13)   # out: most spikes of one channel's hop
P_SIZE = const(14)


def lim_size(ch, n_in, n_out):
    """Words of `lim` for this geometry."""
    return ch * NPL + ch * (ch - 1) // 2 + 2 * n_out * n_in + n_out


class Plausible:
    """The plausibility check of one model's windows (see the module doc).

    `model`: a `device.model.Model` (its `plausible` limits, or None: then
    `check` passes every window). After `check`: `channel`, `reason`, `pp`."""

    def __init__(self, model, scan_fn=None):
        ch = model.channels
        lim = getattr(model, "plausible", None)
        self.on = lim is not None
        self.channels = ch
        self.channel = -1
        self.reason = 0
        self.pp = array("i", bytes(4 * P_SIZE))
        if not self.on:             # no PLAUS_* block (older weights, a stand-in model): no check
            return
        n_in = model.n_in
        pp = self.pp
        pp[P_CH] = ch
        pp[P_N] = model.window
        pp[P_HOP] = model.hop
        pp[P_NIN] = n_in
        pp[P_PER] = n_in // ch
        pp[P_NOUT] = model.n_out
        pp[P_PAIRS] = ch * NPL
        pp[P_CLASSES] = ch * NPL + ch * (ch - 1) // 2
        if len(lim) != lim_size(ch, n_in, model.n_out):
            raise ValueError("%d plausibility limits, %d expected" % (len(lim), lim_size(ch, n_in, model.n_out)))
        # the loader's array itself (`device.model_plausible`), else a copy
        self.lim = lim if isinstance(lim, array) else array("i", lim)
        self.z = model.z16
        self._scan = default_scan() if scan_fn is None else scan_fn

    def check(self, clf, qstats, cls):
        """First implausible channel of the window `clf` just classified, or
        -1; `qstats`: `device.safety.quality.Quality.stats` of the same window; `cls`:
        the class the window would move the hand as, -1 for none (rest)."""
        if not self.on:
            return -1
        pp = self.pp
        pp[P_STRIDE] = len(clf.ring.buf) // self.channels
        pp[P_CLS] = cls + 1
        bad = self._scan(clf.ring.buf, clf.base, clf.feats, self.z, qstats, self.lim, pp)
        self.channel = bad
        self.reason = pp[P_REASON]
        return bad


#: the implementation the check runs: the viper twin where MicroPython has viper (the
#: asm kernel family runs it too), else the definition (a board compiling device/ from
#: .py then compiles only the one it runs)
try:
    from device.safety.plausible_viper import scan as _viper
except (ImportError, SyntaxError):
    _viper = None
    DEFAULT = "python"
else:
    DEFAULT = "viper"


def default_scan():
    """The `scan` the check runs (see DEFAULT)."""
    if _viper is not None:
        return _viper
    from device.safety.plausible_ref import scan as ref
    return ref
