"""Fitting the front-end gain, as a clinic sets the board's jumper before training.

At fitting the user makes a short session (`fitting_steps`: rest, then each
gesture held at the strongest effort they make, rest between) with the board
at its lowest gain step (nothing clips there). `choose_gain` then picks the
board step (`hal_sim.emg.GAIN_STEPS`) for this user from that one recording,
by scaling its counts around mid-rail by step / recording gain (the front end
is linear until it clips):

  the largest step at which the peak, the PEAK_PERCENTILE of |sample -
  mid-rail| on the loudest channel, stays at or below HEADROOM_FRAC of half
  the ADC range; rest's RMS (each rest stretch after REST_SKIP_S, its mean
  removed, the quietest channel) should then stay at or above
  REST_FLOOR_COUNTS. Gain raises both, so no higher step meets the headroom
  and no lower one the floor: when the chosen step misses the floor, no step
  meets both (`GainFit.rest_ok` False; clipping holds the hand, a quiet rest
  only costs resolution, so the headroom wins), and when even the lowest
  step misses the headroom it is chosen (`peak_ok` False).

The rule reads only the fitting recording (any `host.recording.Recording`
with a known gain: a real board's too), never a test session. The training
recordings are then made at the chosen gain (`trainer.defaults`), `trainer
fit` writes it into the weights (GAIN), and `python -m hal_sim` runs its
board at the weights' gain.

    python -m hal_sim.fitting [--subject N] [--json]

prints the subject's fitted gain and the figures behind it.
"""

import argparse
import json
import sys

import numpy as np

from device import config
from hal_sim import emg as emg_mod
from hal_sim.subjects import DEFAULT_SUBJECT, named

# The peak rule's constants were chosen on hal_sim's default script with session seeds 101-110 (not
# the `python -m hal_sim` default 1), on session 5's population (seeds 2, 4, 5, 7-10, 12-14, 23, 25,
# before session 6 recalibrated the subjects): the highest step of every subject whose sessions
# never put 10 % of a window at a rail (the device's rail check) is the one fitted (seeds 9 and 14:
# 1000, the others 500); a headroom of 0.9 gives seed 14 2000, which reaches the rail in 3 windows.
# On session 6's population (`python benchmarks/gain_fitting.py`): seed 9 1000, seed 2 250, the
# others 500, and none of them reaches the rail at its fitted gain.
PEAK_PERCENTILE = 99.9      # of |sample - mid-rail| over the whole fitting recording, per channel
HEADROOM_FRAC = 0.8         # ... at most this share of half the ADC range (2048 counts) on every channel
# Rest at 4 counts RMS: the quantisation noise (1/12 count^2) is 0.5 % of its power, and the quietest
# rest windows (about a fifth of a subject's rest RMS in hal_sim) keep a MAD above the device's
# flat-channel floor (hand_config.FLAT_MAD_Q4, 0.5 counts).
REST_FLOOR_COUNTS = 4.0     # rest RMS at least this on every channel (counts)
REST_SKIP_S = 1.0           # rest RMS skips each rest stretch's first second (the release)
FIT_EFFORT_Z = 1.0          # a firm contraction: exp(z x the subject's effort log sd) x its pattern
                            # (1 sd above its median effort: about the strongest of 6 repetitions)
FIT_HOLD_S = 3.0            # each gesture held this long ...
FIT_REST_S = 3.0            # ... with this much rest before it and at the end
FIT_SEED = 3001             # session seed of the fitting session (recordings' train/test use 1000s/2000s)
FIT_RECORD_GAIN = emg_mod.GAIN_STEPS[0]   # the fitting session is recorded at the lowest step


class FittingError(ValueError):
    """The recording cannot fit a gain (unknown gain, clipped, no rest)."""


def fitting_steps(class_names=config.CLASS_NAMES, hold_s=FIT_HOLD_S, rest_s=FIT_REST_S):
    """([(gesture, seconds)], [repetition per step]) of the fitting session:
    rest, every active gesture in class order one straight after the other,
    rest, the same in reverse order, rest. Each gesture is made twice, once
    entered from another (the co-contraction of a direct change is the
    loudest moment of many subjects' sessions)."""
    rest = class_names[config.REST]
    active = [g for g in class_names if g != rest]
    steps, reps = [], []
    for r, order in enumerate((active, active[::-1])):
        steps.append((rest, rest_s))
        steps += [(g, hold_s) for g in order]
        reps += [r] * (1 + len(order))
    steps.append((rest, rest_s))
    reps.append(1)
    return steps, reps


def strongest_effort(subject):
    """Effort (x pattern) asked for at fitting, the strongest the subject makes
    in everyday use: exp(FIT_EFFORT_Z x its effort log sd), or the top of its
    uniform effort range (legacy subjects)."""
    if subject.effort_log_sd is None:
        return float(subject.rep_force_range[1])
    return float(np.exp(FIT_EFFORT_Z * subject.effort_log_sd))


def fitting_recording(subject=DEFAULT_SUBJECT, gain=FIT_RECORD_GAIN, seed=FIT_SEED, changes=None):
    """The simulated fitting session of `subject` (seed, name or Subject) at
    board `gain`: a trainer Recording."""
    from hal_sim.recordings import simulate_recording
    subj = named(subject)
    return simulate_recording(seed, subject=subj, steps=fitting_steps(subj.class_names), gain=gain,
                              effort=strongest_effort(subj), session="fitting", changes=changes)


class GainFit:
    """What `choose_gain` found: `gain` (V/V), `peak_counts` and
    `rest_rms_counts` [C] at that gain, `peak_ok`, `rest_ok`, and `steps`:
    [(step, loudest peak, quietest rest RMS)] in counts at every step."""

    def __init__(self, gain, peak, rest, steps, limit, recorded_gain):
        self.gain = int(gain)
        self.peak_counts = peak
        self.rest_rms_counts = rest
        self.steps = steps
        self.peak_limit_counts = limit
        self.recorded_gain = recorded_gain
        self.peak_ok = float(peak.max()) <= limit
        self.rest_ok = float(rest.min()) >= REST_FLOOR_COUNTS

    def as_dict(self):
        return {"gain": self.gain, "recorded_gain": self.recorded_gain,
                "peak_counts": [round(float(v), 1) for v in self.peak_counts],
                "rest_rms_counts": [round(float(v), 2) for v in self.rest_rms_counts],
                "peak_limit_counts": self.peak_limit_counts, "rest_floor_counts": REST_FLOOR_COUNTS,
                "peak_ok": self.peak_ok, "rest_ok": self.rest_ok,
                "steps": [{"gain": g, "peak_counts": round(p, 1), "rest_rms_counts": round(r, 2)}
                          for g, p, r in self.steps]}

    def describe(self):
        warn = ""
        if not self.peak_ok:
            warn = "; even the lowest step puts the peak above the headroom"
        elif not self.rest_ok:
            warn = "; rest stays below the %g-count floor at every step that keeps the headroom" \
                   % REST_FLOOR_COUNTS
        return ("front-end gain %d: peak %.0f counts (limit %.0f), quietest rest RMS %.1f counts "
                "(floor %g)%s" % (self.gain, self.peak_counts.max(), self.peak_limit_counts,
                                  self.rest_rms_counts.min(), REST_FLOOR_COUNTS, warn))


def measure(rec):
    """(peak [C], rest RMS [C]) of recording `rec` in its own counts: the
    PEAK_PERCENTILE of |x - mid-rail| and the RMS of its rest stretches (each
    after REST_SKIP_S, mean removed)."""
    x = rec.emg.astype(np.float64)
    mid = (rec.adc_min + rec.adc_max + 1) / 2.0
    inside = np.zeros(rec.n_samples, dtype=bool)
    for s, n in zip(rec.segment_starts, rec.segment_lengths):
        inside[s:s + n] = True
    peak = np.percentile(np.abs(x[inside] - mid), PEAK_PERCENTILE, axis=0)
    skip = int(round(REST_SKIP_S * rec.fs))
    power, count = np.zeros(rec.n_channels), 0
    for s, n in zip(rec.segment_starts, rec.segment_lengths):
        lab = rec.labels[s + skip:s + n]
        if n <= skip or not np.all(lab == config.REST):
            continue
        seg = x[s + skip:s + n]
        power += ((seg - seg.mean(axis=0)) ** 2).sum(axis=0)
        count += len(seg)
    if count == 0:
        raise FittingError("%s: no rest stretch longer than %g s to measure rest on" % (rec.name, REST_SKIP_S))
    return peak, np.sqrt(power / count)


def choose_gain(rec, steps=emg_mod.GAIN_STEPS):
    """The board step for the user of fitting recording `rec` (module doc) -> GainFit."""
    if not rec.gain > 0:
        raise FittingError("%s: the recording's front-end gain is unknown (0): a fitting recording "
                           "needs the gain it was made at" % rec.name)
    peak, rest = measure(rec)
    half = (rec.adc_max - rec.adc_min + 1) / 2.0
    if float(peak.max()) >= half - 1:
        raise FittingError("%s: the fitting recording reaches the ADC rail at gain %g; record it again "
                           "at a lower step" % (rec.name, rec.gain))
    limit = HEADROOM_FRAC * half
    table = []
    for g in sorted(steps):
        k = g / rec.gain
        table.append((int(g), float(peak.max() * k), float(rest.min() * k)))
    under = [g for g, p, _ in table if p <= limit]
    gain = max(under) if under else min(steps)
    k = gain / rec.gain
    return GainFit(gain, peak * k, rest * k, table, limit, float(rec.gain))


def fitted_gain(subject=DEFAULT_SUBJECT, changes=None):
    """GainFit of `subject`'s simulated fitting session (`fitting_recording`)."""
    return choose_gain(fitting_recording(subject, changes=changes))


def main(argv=None):
    from host.checks import EXIT_USAGE, Parser, UsageError
    ap = Parser(prog="python -m hal_sim.fitting", description=__doc__.split("\n\n")[0],
                formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--subject", default=str(DEFAULT_SUBJECT),
                    help="simulated subject: a seed, easy or legacyN (default %(default)s)")
    ap.add_argument("--json", action="store_true", help="last stdout line: one JSON object")
    try:
        a = ap.parse_args(argv)
        try:
            subj = named(a.subject)
        except ValueError as e:
            raise UsageError("--subject: %s" % e) from None
    except UsageError as e:
        print("python -m hal_sim.fitting: error: %s" % e, file=sys.stderr)
        return EXIT_USAGE
    fit = fitted_gain(subj)
    print("subject %s: %s" % (a.subject, fit.describe()))
    for g, p, r in fit.steps:
        print("  gain %4d: peak %6.0f counts, quietest rest RMS %6.1f counts" % (g, p, r))
    if a.json:
        print(json.dumps(dict(fit.as_dict(), subject=a.subject), sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
