"""The definition of the plausibility check's kernel (`device.safety.plausible`
documents the rules, units, slot layouts and bounds); `device.safety.plausible_viper`
is its twin. Also `scan_impls` (every twin, for tests and benchmarks: the App
imports only the one it runs, `device.safety.plausible.default_scan`)."""

from device.safety import quality as _q
from device.safety.plausible import (DIFF_CAP, MU_OFFSET, NPL, P_CH, P_CLASSES, P_CLS, P_DIST, P_HOP, P_N, P_NIN,
                              P_NOUT, P_PAIRS, P_PER, P_REASON, P_SHORT, P_SPIKES, P_STRIDE, PL_ACT_MAX,
                              PL_ACT_MIN, PL_MAINS_ACT, PL_MAINS_Q8, PL_SPIKE, PL_WHITE, REASON_CEILING,
                              REASON_MAINS_ON, REASON_MISFIT, REASON_SHORTED, REASON_SPIKE, REASON_STUCK,
                              SPIKE_MIN, U_CAP)


def scan(buf, base, feats, z, qst, lim, pp):
    """First implausible channel of the window at `base` or -1; its REASON_*
    in pp[P_REASON] (see the module doc). buf: the ring (counts - adc_min);
    feats: the kernels' output (activity at feats[n_in + c]); z: the
    network's normalised inputs (array('h'), Q12); qst: device.safety.quality stats
    of this window (S_DIFF, S_MAINS); lim: limits (`Plausible.lim` layout);
    pp: P_* slots."""
    ch = pp[P_CH]
    stride = pp[P_STRIDE]
    n = pp[P_N]
    h = pp[P_HOP]
    nin = pp[P_NIN]
    hn = h
    if hn > n - 2:
        hn = n - 2
    bad = -1
    why = 0
    most = 0
    c = 0
    while c < ch:
        b = base + c * stride
        e = b + n
        hb = e - h
        if hb < b + 2:
            hb = b + 2
        k = c * NPL
        sl = lim[k + PL_SPIKE]
        sp = 0
        for i in range(hb, e):
            dd = buf[i] - 2 * buf[i - 1] + buf[i - 2]
            if dd < 0:
                dd = -dd
            if dd > sl:
                sp += 1
        if sp > most:
            most = sp
        if bad < 0:
            a = feats[nin + c]
            dif = qst[c * _q.NSTAT + _q.S_DIFF]
            if dif < 0x40000:
                wh = (dif << 12) // (hn * a + 1)
            else:
                wh = dif // (((hn * a) >> 12) + 1)
            r = 0
            if a > lim[k + PL_ACT_MAX]:
                r = REASON_CEILING
            elif a < lim[k + PL_ACT_MIN] or wh > lim[k + PL_WHITE]:
                r = REASON_STUCK
            elif sp >= SPIKE_MIN:
                r = REASON_SPIKE
            elif qst[c * _q.NSTAT + _q.S_MAINS] < lim[k + PL_MAINS_Q8] and a >= lim[k + PL_MAINS_ACT]:
                r = REASON_MAINS_ON
            if r:
                bad = c
                why = r
        c += 1
    pp[P_SPIKES] = most
    # channel pairs: near-identical signals
    best = 256
    j = pp[P_PAIRS]
    a = 0
    while a < ch:
        ba = base + a * stride + n
        da = qst[a * _q.NSTAT + _q.S_DIFF]
        bb_ = a + 1
        while bb_ < ch:
            bb = base + bb_ * stride + n
            s = 0
            i = h
            if i > n - 2:
                i = n - 2
            while i > 0:
                g = (buf[ba - i] - buf[ba - i - 1]) - (buf[bb - i] - buf[bb - i - 1])
                if g < 0:
                    g = -g
                s += g
                i -= 1
            den = da + qst[bb_ * _q.NSTAT + _q.S_DIFF]
            if s < 0x400000:
                r = (s << 8) // (den + 1)
            else:
                r = s // ((den >> 8) + 1)
            if r < best:
                best = r
            if bad < 0 and r < lim[j]:
                bad = bb_
                why = REASON_SHORTED
            j += 1
            bb_ += 1
        a += 1
    pp[P_SHORT] = best
    # the class the window would move the hand as
    cls = pp[P_CLS] - 1
    pp[P_DIST] = 0
    if cls >= 0:
        o = pp[P_CLASSES] + cls * nin
        si = pp[P_CLASSES] + pp[P_NOUT] * nin + cls * nin
        d = 0
        top = -1
        arg = 0
        for i in range(nin):
            e = z[i] - (lim[o + i] - MU_OFFSET)
            if e < 0:
                e = -e
            if e > DIFF_CAP:
                e = DIFF_CAP
            u = (e * lim[si + i]) >> 12
            if u > U_CAP:
                u = U_CAP
            if u > top:
                top = u
                arg = i
            d += u * u
        pp[P_DIST] = d
        if bad < 0 and d > lim[pp[P_CLASSES] + 2 * pp[P_NOUT] * nin + cls]:
            bad = arg // pp[P_PER]
            why = REASON_MISFIT
    pp[P_REASON] = why
    return bad


def scan_impls():
    """{name: scan}: the definition and, where MicroPython has viper, its twin."""
    from device.safety.plausible import _viper
    out = {"python": scan}
    if _viper is not None:
        out["viper"] = _viper
    return out
