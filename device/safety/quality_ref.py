"""The Python definition of the quality rules (`device.safety.quality`'s module
doc): `measure` (raw figures of each channel's window) and `judge` (steps,
ratios, baselines and the first bad channel). The viper and inline-Thumb
twins (`quality_viper`, `quality_measure_viper`, `quality_asm`) give the same
integers; `device.safety.quality` imports them where they are the default
(`measure_impls`, `judge_impls`: everywhere else)."""

from device.safety.quality import (BASE_SHIFT, FLAT_STEP, J_CH, J_CLIP, J_FLAT, J_FRESH, J_HN, J_LIM,
                                   J_REASON, L_DIFF_MIN, L_DRIFT_Q4, L_LEVEL_Q4, L_MAINS_DIFF, L_MAINS_Q8,
                                   L_RUN_MAX, L_STEP_Q4, L_STEP_R_Q4, L_TREND, L_TREND_R_Q4, L_WTREND,
                                   L_WTREND_R_Q4, NLIM, NSTAT, P_CH, P_HOP, P_K50, P_K60, P_N, P_RUN_REF,
                                   P_STRIDE, P_TDEN, P_WDEN, P_WSHIFT, REASON_CONTACT, REASON_DRIFT,
                                   REASON_DROPOUT, REASON_MAINS, REASON_OK, REASON_RAIL, REASON_STEP,
                                   S_ABS, S_DIFF, S_DRIFT, S_MAINS, S_MEAN, S_RUN, S_STEP, S_STEP_R,
                                   S_TREND, S_TREND_R, S_WTREND, S_WTREND_R)


def measure(buf, base, p, st):
    """Raw figures of each channel's window into st (see the module doc);
    S_STEP and S_DRIFT are left for `Quality` (they need its state)."""
    n = p[P_N]
    h = p[P_HOP]
    k50 = p[P_K50]
    k60 = p[P_K60]
    tden = p[P_TDEN]
    wden = p[P_WDEN]
    wsh = p[P_WSHIFT]
    first = p[P_RUN_REF]
    o = 0
    for c in range(p[P_CH]):
        b = base + c * p[P_STRIDE]
        e = b + n
        s = 0
        for i in range(b, e):
            s += buf[i]
        m = s // n
        hb = e - h
        if hb < b + 2:
            hb = b + 2
        ab = 0
        run = 0
        best = 0
        dif = 0
        hs = 0
        sj = 0
        r50 = 0
        r60 = 0
        wj = 0
        ws = 0
        p2 = buf[b] - m
        p1 = p2
        a = p2                  # the flat run's reference
        for i in range(b, e):
            x = buf[i]
            xs = x >> wsh
            wj += (i - b) * xs
            ws += xs
            d = x - m
            if d < 0:
                ab -= d
            else:
                ab += d
            g = d - a
            if g < 0:
                g = -g
            if g <= FLAT_STEP:
                run += 1
                if run > best:
                    best = run
                if not first:
                    a = d
            else:
                run = 0
                a = d
            if i >= hb:
                g = d - p1
                if g < 0:
                    g = -g
                dif += g
                hs += x
                sj += (i - hb) * x
                q = d + p2
                r = q - ((k50 * p1) >> 12)
                if r < 0:
                    r = -r
                r50 += r
                r = q - ((k60 * p1) >> 12)
                if r < 0:
                    r = -r
                r60 += r
            p2 = p1
            p1 = d
        hn = e - hb
        if r60 < r50:
            r50 = r60
        st[o + S_DIFF] = dif
        st[o + S_RUN] = best + 1 if best else 0
        if r50 < 0x1000000:
            st[o + S_MAINS] = (r50 << 5) // ((dif >> 3) + 1)
        else:
            st[o + S_MAINS] = r50 // ((dif >> 8) + 1)
        st[o + S_ABS] = ab
        st[o + S_MEAN] = (hs << 4) // hn
        t = 2 * sj - (hn - 1) * hs
        if t < 0:
            st[o + S_TREND] = -((6 * -t) // tden)
        else:
            st[o + S_TREND] = (6 * t) // tden
        t = 2 * wj - (n - 1) * ws
        if t < 0:
            st[o + S_WTREND] = -(((6 * -t) // wden) << wsh)
        else:
            st[o + S_WTREND] = ((6 * t) // wden) << wsh
        o += NSTAT


def judge(st, bl, lim, clipped, jp):
    """Steps and ratios of the measured figures in `st` and the rules of the
    module doc, channel by channel: updates the baselines `bl` (Q4 counts),
    writes S_STEP, S_STEP_R, S_TREND_R, S_WTREND_R (and S_DRIFT with limits),
    returns the first bad channel or -1 and leaves its REASON_* in jp[J_REASON].
    `lim`: the per-channel limits (read only if jp[J_LIM]); `clipped`: per-channel
    samples at a rail; jp: J_* slots."""
    hn = jp[J_HN]
    clip_max = jp[J_CLIP]
    flat_sum = jp[J_FLAT]
    fresh = jp[J_FRESH]
    has_lim = jp[J_LIM]
    bad = -1
    why = REASON_OK
    o = 0
    k = 0
    for c in range(jp[J_CH]):
        mean = st[o + S_MEAN]
        b = mean if fresh else bl[c]
        step = mean - b
        if step < 0:
            step = -step
        b += (mean - b) >> BASE_SHIFT
        bl[c] = b
        dif = st[o + S_DIFF]
        md = ((dif << 4) // hn) + 16
        st[o + S_STEP] = step
        step_r = (step << 4) // md
        st[o + S_STEP_R] = step_r
        trs = st[o + S_TREND]
        tr = -trs if trs < 0 else trs
        tr_r = (tr << 4) // md
        st[o + S_TREND_R] = tr_r
        wts = st[o + S_WTREND]
        wt = -wts if wts < 0 else wts
        wt_r = (wt << 4) // md
        st[o + S_WTREND_R] = wt_r
        r = REASON_OK
        if clipped[c] >= clip_max:
            r = REASON_RAIL
        elif not has_lim:
            if st[o + S_ABS] < flat_sum:
                r = REASON_CONTACT
        else:
            dr = b - lim[k + L_LEVEL_Q4]
            if dr < 0:
                dr = -dr
            st[o + S_DRIFT] = dr
            if dif < lim[k + L_DIFF_MIN]:
                r = REASON_CONTACT
            elif st[o + S_RUN] > lim[k + L_RUN_MAX]:
                r = REASON_DROPOUT
            elif st[o + S_MAINS] < lim[k + L_MAINS_Q8] and dif > lim[k + L_MAINS_DIFF]:
                r = REASON_MAINS
            elif step > lim[k + L_STEP_Q4] and step_r > lim[k + L_STEP_R_Q4]:
                r = REASON_STEP
            elif dr > lim[k + L_DRIFT_Q4]:
                r = REASON_DRIFT
            elif tr > lim[k + L_TREND] and tr_r > lim[k + L_TREND_R_Q4]:
                r = REASON_DRIFT
            elif wt > lim[k + L_WTREND] and wt_r > lim[k + L_WTREND_R_Q4] and (trs < 0) == (wts < 0):
                r = REASON_DRIFT
        if r != REASON_OK and bad < 0:
            bad = c
            why = r
        o += NSTAT
        k += NLIM
    jp[J_REASON] = why
    return bad
