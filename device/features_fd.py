"""Frequency-domain EMG features ("fd8", the paper's second pipeline): the
reference definition, integer maths.

Per channel: d = x - m (floor mean, as in `features_td`), v = d >> pre,
a radix-2 decimation-in-time FFT of v (N = window, a power of two 8..1024,
in place on int16 scratch, bit-reversed load), then for each of the
channel's 8 selected bins k the power
  P_k = (re_k**2 >> 1) + (im_k**2 >> 1)        in (counts / 2**pre / 2**h)**2 / 2
where h is the number of butterfly stages that halve (bit s of `mask` set:
stage s computes (a +/- t) >> 1 instead of a +/- t). Twiddles are
W_j = c_j - i*s_j with c, s = round(16384 * cos/sin(2*pi*j/N)) (Q14, from
`luts.COS_Q14`), t = ((b_re*c + b_im*s) >> 14) + i*((b_im*c - b_re*s) >> 14).

`fft_schedule(window, span)` picks pre and mask statically so that every
real/imaginary part stays within +/-32752 (int16 scratch; each square < 2**30,
each product < 2**29): start with |v| <= M = (span >> pre) + 1 <= 2**14; a
stage that would take the bound 2*M + 4 past 32752 halves (M -> M + 4).
For 12-bit windows of 128: pre 0, mask 0b1111100 (stages 2..6 halve), so the
spectrum is X/32 (a full-scale square wave reaches 8190 of the 32752 allowed);
16-bit: pre 2, mask 0b1111111.

FEATURE_PARAMS of an fd8 weights module: (pre, mask, bins of channel 0 (8),
bins of channel 1, ...), bins in 0..N/2-1 (bin k is k*fs/N Hz wide band
centred there). After the 8*channels powers the kernel writes each channel's
MAD in Q4 counts at out[8*channels + c], as the time-domain kernels do.
"""

from array import array

from device.luts import COS_Q14

BINS_PER_CHANNEL = 8
PART_LIMIT = 32752      # bound on every real/imaginary part (int16 scratch)
STAGE_SLACK = 4         # rounding growth allowed per butterfly stage


def fft_schedule(window, span):
    """(pre, mask) for an N-point FFT of deviations up to `span` counts."""
    pre = 0
    while (span >> pre) + 1 > (1 << 14):
        pre += 1
    m = (span >> pre) + 1
    mask = 0
    s = 0
    h = 1
    while h < window:
        if 2 * m + STAGE_SLACK <= PART_LIMIT:
            m = 2 * m + STAGE_SLACK
        else:
            mask |= 1 << s
            m = m + STAGE_SLACK
        s += 1
        h <<= 1
    return pre, mask


def _cos1024(k):
    # cos(2*pi*k/1024) in Q14 for any integer k, from the quarter-wave table
    k &= 1023
    if k <= 256:
        return COS_Q14[k]
    if k <= 512:
        return -COS_Q14[512 - k]
    if k <= 768:
        return -COS_Q14[k - 512]
    return COS_Q14[1024 - k]


class FFTPlan:
    """Tables and scratch for `fd8` on `channels` windows of `window` samples.

    p (array('i')): [N, stride, channels, pre, mask, log2 N]; rev: bit-reversal
    permutation; tw: cos then sin of 2*pi*j/N for j < N/2 (Q14); bins (array('H'));
    re, im: int16 scratch of N."""

    def __init__(self, window, channels, feature_params, stride=0):
        n = window
        lg = 0
        while (1 << lg) < n:
            lg += 1
        if (1 << lg) != n or not 8 <= n <= 1024:
            raise ValueError("fd8 needs a power-of-two window 8..1024, got %d" % n)
        pre, mask = feature_params[0], feature_params[1]
        bins = feature_params[2:]
        if len(bins) != BINS_PER_CHANNEL * channels:
            raise ValueError("fd8 needs %d bins for %d channels, got %d"
                             % (BINS_PER_CHANNEL * channels, channels, len(bins)))
        for k in bins:
            if not 0 <= k < n // 2:
                raise ValueError("fd8 bin %d outside 0..%d" % (k, n // 2 - 1))
        self.p = array("i", (n, stride, channels, pre, mask, lg))
        rev = array("H", bytes(2 * n))
        for i in range(n):
            r = 0
            x = i
            for _ in range(lg):
                r = (r << 1) | (x & 1)
                x >>= 1
            rev[i] = r
        self.rev = rev
        half = n // 2
        tw = array("h", bytes(4 * half))
        step = 1024 // n
        for j in range(half):
            tw[j] = _cos1024(j * step)
            tw[half + j] = _cos1024(256 - j * step)      # sin = cos(pi/2 - x)
        self.tw = tw
        self.bins = array("H", bins)
        self.re = array("h", bytes(2 * n))
        self.im = array("h", bytes(2 * n))


def fd8(buf, base, plan, out):
    """Selected bin powers per channel into out[8c .. 8c+7], MAD at out[8*ch + c]."""
    p = plan.p
    n = p[0]
    ch = p[2]
    pre = p[3]
    mask = p[4]
    rev = plan.rev
    tw = plan.tw
    re = plan.re
    im = plan.im
    bins = plan.bins
    half = n >> 1
    for c in range(ch):
        b = base + c * p[1]
        s = 0
        for i in range(b, b + n):
            s += buf[i]
        m = s // n
        ab = 0
        for i in range(n):
            d = buf[b + rev[i]] - m
            ab += d if d >= 0 else -d
            re[i] = d >> pre
            im[i] = 0
        h = 1
        stage = 0
        while h < n:
            step = half // h
            sc = (mask >> stage) & 1
            start = 0
            while start < n:      # (a range with a variable step would allocate)
                k = 0
                for j in range(start, start + h):
                    cw = tw[k]
                    sw = tw[half + k]
                    q = j + h
                    br = re[q]
                    bi = im[q]
                    tr = (br * cw + bi * sw) >> 14
                    ti = (bi * cw - br * sw) >> 14
                    ar = re[j]
                    ai = im[j]
                    if sc:
                        re[j] = (ar + tr) >> 1
                        im[j] = (ai + ti) >> 1
                        re[q] = (ar - tr) >> 1
                        im[q] = (ai - ti) >> 1
                    else:
                        re[j] = ar + tr
                        im[j] = ai + ti
                        re[q] = ar - tr
                        im[q] = ai - ti
                    k += step
                start += 2 * h
            h <<= 1
            stage += 1
        o = c * 8
        for q in range(8):
            k = bins[o + q]
            x = re[k]
            y = im[k]
            out[o + q] = ((x * x) >> 1) + ((y * y) >> 1)
        out[8 * ch + c] = (ab << 4) // n
