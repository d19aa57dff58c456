"""Time-domain EMG features in integer maths: the reference definition.

Kernels read one window per channel from a `RingBuffer.buf` (unsigned counts,
`count - adc_min`) and write integer features into an `array('i')`.
Signature (same for the viper twins in `features_td_viper`):
`kernel(buf, base, p, out)`: channel c's window is `buf[base + c*p[P_STRIDE] :
... + p[P_N]]`; `p` is an `array('i')` of parameters (indices below).

With N = window length, S = sum(x), m = S // N (floor mean) and d = x - m:

"td3" (the paper's set), per channel, in this order:
  VAR = sum((d >> p[P_VSHIFT]) ** 2) // (N - 1)   counts**2 / 4**vshift
  MAD = (16 * sum(|d|)) // N                      Q4 counts (16 = 1 count)
  WL  = sum(|x[n+1] - x[n]|)                      counts per window
"hudgins4" (Hudgins et al. 1993), per channel, in this order:
  MAV = (16 * sum(|d|)) // N                      Q4 counts; on the mean-removed
        window (the board's signal carries a mid-rail bias), so MAV == MAD
  WL  as above
  ZC  = #{n : d[n] and d[n+1] have opposite signs (neither 0) and
             |x[n] - x[n+1]| >= p[P_ZC_T]}        count
  SSC = #{n in 1..N-2 : a = x[n] - x[n-1], b = x[n] - x[n+1] both > 0 or both
             < 0, and max(|a|, |b|) >= p[P_SSC_T]}  count

After the F = channels * per_channel features, each kernel also writes every
channel's MAD/MAV at out[F + c] (the contraction level the controller reads)
and the number of its samples at either ADC rail (0 or span, i.e. clipped) at
out[F + channels + c] (signal quality: a saturated or lifted electrode).

vshift is the smallest shift that keeps sum((d >> vshift)**2) below 2**30 for
any input in the ADC range (`device.model.var_shift`): 0 for 12-bit windows of
128, 4 for 16-bit ones. All sums are of non-negative terms, so partial sums
never exceed the final value; the bounds are checked at model load.
"""

P_N = 0         # window length (samples)
P_STRIDE = 1    # slots between channels in buf
P_CH = 2        # channels
P_VSHIFT = 3    # right shift of deviations before squaring (VAR)
P_ZC_T = 4      # ZC dead-zone (counts)
P_SSC_T = 5     # SSC dead-zone (counts)
P_SPAN = 6      # ADC span (counts): slots holding 0 or span are at a rail
P_SIZE = 7


def var_shift(window, span):
    """Smallest shift s with sum((d >> s)**2) < 2**30 for every window of
    `window` samples spanning at most `span` counts. Bound used (Popoviciu:
    sum((x - mean)**2) <= N*R**2/4; the floor mean adds <= N; the shift's floor
    adds < 2*sum(|d|)/2**s + N with sum(|d|) <= N*(R/2 + 1)):
    B(s) = (N*R*R//4 + N) // 4**s + N*(R + 2) // 2**s + N."""
    n = window
    r = span
    s = 0
    while (n * r * r // 4 + n) // (1 << (2 * s)) + n * (r + 2) // (1 << s) + n >= (1 << 30):
        s += 1
    return s


def td3(buf, base, p, out):
    """Paper features: VAR, MAD, WL per channel into out[3c .. 3c+2]."""
    n = p[P_N]
    vs = p[P_VSHIFT]
    span = p[P_SPAN]
    ch = p[P_CH]
    o = 0
    for c in range(ch):
        b = base + c * p[P_STRIDE]
        e = b + n
        s = 0
        r = 0
        for i in range(b, e):
            x = buf[i]
            s += x
            if x == 0 or x == span:
                r += 1
        m = s // n
        sq = 0
        ab = 0
        wl = 0
        prev = buf[b]
        for i in range(b, e):
            x = buf[i]
            d = x - m
            if d < 0:
                ab -= d
            else:
                ab += d
            d >>= vs
            sq += d * d
            d = x - prev
            if d < 0:
                wl -= d
            else:
                wl += d
            prev = x
        out[o] = sq // (n - 1)
        out[o + 1] = (ab << 4) // n
        out[o + 2] = wl
        out[3 * ch + c] = out[o + 1]
        out[4 * ch + c] = r
        o += 3


def hudgins4(buf, base, p, out):
    """Hudgins features: MAV, WL, ZC, SSC per channel into out[4c .. 4c+3]."""
    n = p[P_N]
    zt = p[P_ZC_T]
    st = p[P_SSC_T]
    span = p[P_SPAN]
    ch = p[P_CH]
    o = 0
    for c in range(ch):
        b = base + c * p[P_STRIDE]
        e = b + n
        s = 0
        r = 0
        for i in range(b, e):
            x = buf[i]
            s += x
            if x == 0 or x == span:
                r += 1
        m = s // n
        ab = 0
        wl = 0
        zc = 0
        ssc = 0
        prev = buf[b]
        a = 0                       # x[n] - x[n-1] of the previous step
        for i in range(b, e):
            x = buf[i]
            d = x - m
            if d < 0:
                ab -= d
            else:
                ab += d
            if i > b:
                dp = prev - m
                g = x - prev        # x[n+1] - x[n] seen from prev
                ag = g if g >= 0 else -g
                wl += ag
                if ((dp > 0 and d < 0) or (dp < 0 and d > 0)) and ag >= zt:
                    zc += 1
                if i > b + 1:
                    # slope change at prev: a = prev - x[n-1], -g = prev - x[n+1]
                    if (a > 0 and g < 0) or (a < 0 and g > 0):
                        aa = a if a >= 0 else -a
                        if aa >= st or ag >= st:
                            ssc += 1
                a = g
            prev = x
        out[o] = (ab << 4) // n
        out[o + 1] = wl
        out[o + 2] = zc
        out[o + 3] = ssc
        out[4 * ch + c] = out[o]
        out[5 * ch + c] = r
        o += 4
