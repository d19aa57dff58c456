"""Frequency-domain EMG features ("fd8", the paper's second pipeline): the
reference definition, integer maths.

Per channel: d = x - m (floor mean, as in `features_td`), v = d >> pre, then
a radix-2 decimation-in-time FFT of v (N = window, a power of two 8..1024,
in place on int16 scratch, bit-reversed load) in block floating point: before
each stage, while the largest |part| (real or imaginary) shifted right by s
exceeds BFP_LIMIT, s grows; every part is shifted right by s and the
channel's exponent e grows by s. Twiddles are W_j = c_j - i*s_j with
c, s = round(16384 * cos/sin(2*pi*j/N)) (Q14, from `luts_fft.COS_Q14`);
t = ((b_re*c + b_im*s + 8192) >> 14) + i*((b_im*c - b_re*s + 8192) >> 14) (rounded);
a, b -> a + t, a - t.
For each of the channel's 8 selected bins k the feature is the power
  P_k = ((re_k**2 >> 1) + (im_k**2 >> 1)) << 2e, saturated at 2**30 - 1,
in (counts / 2**pre)**2 / 2 (the unscaled DFT of v).

Bounds: a stage at most multiplies the largest part by 1 + sqrt(2) (plus 2 for
rounding), so parts <= BFP_LIMIT before a stage stay <= PART_LIMIT = 32752
after it: int16 scratch never wraps, every product is < 2**29, every twiddle
sum < 2**30 and each square < 2**30. `pre` = `fd_pre(span)` makes the first
load fit: (span >> pre) <= PART_LIMIT (0 for 12-bit, 2 for 16-bit ADCs).
Block floating point keeps small (rest) spectra at full resolution while a
full-scale square wave still cannot overflow. Accuracy: each part is within 1 %
of the window's largest |X_k| of the exact DFT (measured <= 0.6 % for N = 16..1024,
tests/test_features_fd.py).

FEATURE_PARAMS of an fd8 weights module: (pre, bins of channel 0 (8), bins of
channel 1, ...), bins in 0..N/2-1 (bin k is centred on k*fs/N Hz). After the
8*channels powers the kernel writes each channel's MAD in Q4 counts at
out[8*channels + c] and its count of samples at an ADC rail at
out[9*channels + c], as the time-domain kernels do.
"""

from array import array

from device.dsp.luts_fft import COS_Q14

BINS_PER_CHANNEL = 8
PART_LIMIT = 32752      # bound on every real/imaginary part (int16 scratch)
BFP_LIMIT = 13560       # largest part allowed into a stage: (1 + sqrt 2) * 13560 + 2 < 32752
POWER_MAX = (1 << 30) - 1


def fd_pre(span):
    """Input shift so deviations of up to `span` counts load within PART_LIMIT."""
    pre = 0
    while (span >> pre) > PART_LIMIT:
        pre += 1
    return pre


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

    p (array('i')): [N, stride, channels, pre, span, log2 N]; rev: bit-reversal
    permutation; tw: cos then sin of 2*pi*j/N for j < N/2 (Q14); bins (array('H'));
    re, im: int16 scratch of N."""

    def __init__(self, window, channels, feature_params, stride=0, span=0):
        n = window
        lg = 0
        while (1 << lg) < n:
            lg += 1
        if (1 << lg) != n or not 8 <= n <= 1024:
            raise ValueError("fd8 needs a power-of-two window 8..1024, got %d" % n)
        pre = feature_params[0]
        bins = feature_params[1:]
        if len(bins) != BINS_PER_CHANNEL * channels:
            raise ValueError("fd8 needs %d bins for %d channels, got %d"
                             % (BINS_PER_CHANNEL * channels, channels, len(bins)))
        for k in bins:
            if not 0 <= k < n // 2:
                raise ValueError("fd8 bin %d outside 0..%d" % (k, n // 2 - 1))
        self.p = array("i", (n, stride, channels, pre, span, lg))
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
    rev = plan.rev
    tw = plan.tw
    re = plan.re
    im = plan.im
    bins = plan.bins
    span = p[4]
    half = n >> 1
    for c in range(ch):
        b = base + c * p[1]
        s = 0
        r = 0
        for i in range(b, b + n):
            x = buf[i]
            s += x
            if x == 0 or x == span:
                r += 1
        m = s // n
        ab = 0
        for i in range(n):
            d = buf[b + rev[i]] - m
            ab += d if d >= 0 else -d
            re[i] = d >> pre
            im[i] = 0
        e = 0
        h = 1
        while h < n:
            mx = 0
            for i in range(n):
                v = re[i]
                if v < 0:
                    v = -v
                if v > mx:
                    mx = v
                v = im[i]
                if v < 0:
                    v = -v
                if v > mx:
                    mx = v
            sh = 0
            while (mx >> sh) > BFP_LIMIT:
                sh += 1
            if sh:
                e += sh
                for i in range(n):
                    re[i] = re[i] >> sh
                    im[i] = im[i] >> sh
            step = half // h
            start = 0
            while start < n:      # (a range with a variable step would allocate)
                k = 0
                for j in range(start, start + h):
                    cw = tw[k]
                    sw = tw[half + k]
                    q = j + h
                    br = re[q]
                    bi = im[q]
                    tr = (br * cw + bi * sw + 8192) >> 14
                    ti = (bi * cw - br * sw + 8192) >> 14
                    ar = re[j]
                    ai = im[j]
                    re[j] = ar + tr
                    im[j] = ai + ti
                    re[q] = ar - tr
                    im[q] = ai - ti
                    k += step
                start += 2 * h
            h <<= 1
        o = c * 8
        lim = POWER_MAX >> (2 * e)
        for q in range(8):
            k = bins[o + q]
            x = re[k]
            y = im[k]
            pw = ((x * x) >> 1) + ((y * y) >> 1)
            out[o + q] = POWER_MAX if pw > lim else pw << (2 * e)
        out[8 * ch + c] = (ab << 4) // n
        out[9 * ch + c] = r
