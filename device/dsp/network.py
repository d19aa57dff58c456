"""Fixed-point shallow network (F-H-K, tansig hidden, softmax out): reference kernel.

`mlp(m, feats, out) -> class index`, where `m` is a `device.model.Model`:
  m.dims  array('i'): [F, H, K, log2 (0/1), f1, f2]
  m.w16   array('h'): pre[F] | off[F] | mul[F] | W1[H*F] (row j: W1[j*F + i]) | W2[K*H]
  m.b32   array('i'): b1[H] | b2[K], each stored as value + BIAS_OFFSET (>= 0)
  m.z16   array('h'): scratch, z[F] then h[H]
  feats   array('i'): F non-negative integer features (`device.dsp.features_td`)
  out     array('i'): K logits (Q(12 + f2)), the winner's confidence (Q14),
          then K words of scratch (Q4 logits + BIAS_OFFSET, for the viper twin)

Per input i:  u = LOG2Q8(v) if log2 else v;  t = min(u >> pre_i, 32767)
              z_i = clamp(((t - off_i) * mul_i) >> 8, -32767, 32767)   Q12
Hidden j:     a_j = (b1_j + sum_i W1_ji * z_i) >> f1                   Q12
              h_j = tansig(a_j) by TANH_Q12 with linear interpolation  Q12
Output k:     l_k = b2_k + sum_j W2_kj * h_j                          Q(12 + f2)
Winner:       first k with the largest l_k; with q_k = l_k >> (8 + f2) (Q4),
              confidence = 16384 * 16384 // sum_k EXP_Q14[q_max - q_k]  Q14
              (terms with q_max - q_k >= 256 weigh 0)
LOG2Q8(v) = 256 * floor(log2(v + 1)) + LOG2_Q8[next 7 bits]: log2(1 + v) in
Q8, at most 0.013 below the exact value. Bounds (|acc| < 2**30 for any input)
are checked when the model loads (`device.model`).
"""

from device.config import BIAS_OFFSET as _BIAS
from device.dsp.luts import EXP_Q14, LOG2_Q8, TANH_Q12


def log2q8(v):
    """log2(1 + v) in Q8 for 0 <= v < 2**30 (integer, table-driven)."""
    if v >= 0x3FFFFFFF:         # 1 + v = 2**30 would be a long int (heap) on 32-bit ports
        return 30 << 8
    x = v + 1
    b = 0                       # floor(log2 x) by binary search
    t = x
    if t >= 0x10000:
        t >>= 16
        b += 16
    if t >= 0x100:
        t >>= 8
        b += 8
    if t >= 0x10:
        t >>= 4
        b += 4
    if t >= 4:
        t >>= 2
        b += 2
    if t >= 2:
        b += 1
    if b >= 7:
        mant = (x >> (b - 7)) & 127
    else:
        mant = (x << (7 - b)) & 127
    return (b << 8) + LOG2_Q8[mant]


def tansig_q12(a):
    """tanh of a Q12 value, Q12 result. The 257-entry table (514 bytes) with
    linear interpolation is within 4.1e-4 of math.tanh (measured over
    |a| <= 9.8, tests/test_network.py): table rounding, the interpolation
    floor and curvature, each about one Q12 step."""
    neg = a < 0
    if neg:
        a = -a
    i = a >> 7
    if i >= 256:
        y = TANH_Q12[256]
    else:
        y0 = TANH_Q12[i]
        y = y0 + (((TANH_Q12[i + 1] - y0) * (a & 127)) >> 7)
    return -y if neg else y


def mlp(m, feats, out):
    d = m.dims
    nf = d[0]
    nh = d[1]
    nk = d[2]
    lg = d[3]
    f1 = d[4]
    f2 = d[5]
    w = m.w16
    b = m.b32
    z = m.z16
    for i in range(nf):
        u = feats[i]
        if lg:
            u = log2q8(u)
        t = u >> w[i]
        if t > 32767:
            t = 32767
        t = ((t - w[nf + i]) * w[2 * nf + i]) >> 8
        if t > 32767:
            t = 32767
        elif t < -32767:
            t = -32767
        z[i] = t
    k = 3 * nf
    for j in range(nh):
        acc = b[j] - _BIAS
        for i in range(nf):
            acc += w[k] * z[i]
            k += 1
        z[nf + j] = tansig_q12(acc >> f1)
    best = 0
    lmax = 0
    for o in range(nk):
        acc = b[nh + o] - _BIAS
        for j in range(nh):
            acc += w[k] * z[nf + j]
            k += 1
        out[o] = acc
        out[nk + 1 + o] = (acc >> (8 + f2)) + _BIAS
        if o == 0 or acc > lmax:
            lmax = acc
            best = o
    sh = 8 + f2
    tot = 0
    for o in range(nk):
        g = (lmax >> sh) - (out[o] >> sh)
        if g < 256:
            tot += EXP_Q14[g]
    out[nk] = (EXP_Q14[0] << 14) // tot
    return best
