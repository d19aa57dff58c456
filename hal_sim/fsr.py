"""Force-sensing resistor (Interlink FSR-402 class) in a voltage divider.

Force -> resistance, the power law of the FSR-402 datasheet over ~0.2-10 N:
  R(F) = R_1N * (F / 1 N) ** -EXPONENT,  R_1N = 6 kOhm, EXPONENT = 0.78,
clamped at R_MIN (saturation at high force). Below the break force
BREAK_N (0.15 N) the film is open: R_OPEN = 10 MOhm.
Divider: 3.3 V -> FSR -> ADC node -> R_DIV = 10 kOhm -> GND, so the reading
rises with force: counts = round(4095 * R_DIV / (R_DIV + R)) on a 12-bit ADC
at 3.3 V, plus +/-1 count of deterministic dither (a function of time and
region, so every interpreter sees the same value).
Reference points: 0 N -> 4, 0.2 N -> 1319, 0.5 N -> 2017, 1 N -> 2559, 5 N -> 3497,
10 N -> 3724 counts.
"""

import math

R_1N_OHM = 6000.0
EXPONENT = 0.78
R_MIN_OHM = 250.0
R_OPEN_OHM = 10e6
BREAK_N = 0.15
R_DIV_OHM = 10000.0
FULL_SCALE = 4095          # 12-bit ADC at 3.3 V (ratiometric: the divider runs off the reference)


def resistance(force_n):
    """FSR resistance (ohm) at `force_n` newtons."""
    if force_n < BREAK_N:
        return R_OPEN_OHM
    return max(R_MIN_OHM, R_1N_OHM * force_n ** -EXPONENT)


def counts_of(force_n):
    """Noise-free divider reading (counts, float) at `force_n`."""
    r = resistance(force_n)
    return FULL_SCALE * R_DIV_OHM / (R_DIV_OHM + r)


def force_of_counts(counts):
    """Inverse of `counts_of` (N) for counts above the open-film reading."""
    if counts <= counts_of(0.0) + 0.5:
        return 0.0
    r = R_DIV_OHM * (FULL_SCALE / counts - 1.0)
    if r <= R_MIN_OHM:
        return (R_1N_OHM / R_MIN_OHM) ** (1.0 / EXPONENT)
    return (R_1N_OHM / r) ** (1.0 / EXPONENT)


def _dither(t_sample, region):
    """-1, 0 or +1, a fixed hash of (sample index, region)."""
    h = (t_sample * 2654435761 + region * 40503 + 12345) & 0xFFFFFFFF
    h ^= h >> 15
    h = (h * 2246822519) & 0xFFFFFFFF
    h ^= h >> 13
    return (h % 3) - 1


def read(force_n, t_sample=0, region=0):
    """ADC reading (int 0..FULL_SCALE) of the divider at `force_n`."""
    c = int(math.floor(counts_of(force_n) + 0.5)) + _dither(t_sample, region)
    return min(max(c, 0), FULL_SCALE)
