"""Simulated training recordings in the trainer's format (`trainer.recording`).

A recording session is what a user does when the trainer prompts them
(`host.prompts`, as `trainer record` does): for each repetition, every active
gesture once in a shuffled order, each held `hold_s` seconds; `direct` of them
(default `host.prompts.DIRECT`) follow the gesture before directly, the others
are preceded by `rest_s` seconds of rest (`--direct 0`: rest before every
gesture, the protocol of recordings made before direct changes were prompted).
Every step is one segment labelled with the prompted gesture (the reaction, the
release of the previous gesture, the onset ramp and the motion artefact at each
change are inside the segment, as in a real recording).
Sessions of one subject differ in their seed: noise, effort per repetition,
electrode gain after re-donning (`hal_sim.emg.SESSION_GAIN_SPREAD`).

    python -m hal_sim.recordings --out DIR [--subject-seed 1] [--train-sessions 4]
        [--test-sessions 1] [--reps 4] [--hold 3] [--rest 2] [--direct 2] [--gain 1000] [--fs 2000]
        [--efforts 0.5,1,1.5]

writes DIR/train/sim_sNN_kKKKK.npz and DIR/test/... (seeds TRAIN_SEED_BASE + k
and TEST_SEED_BASE + k, never the small seeds `python -m hal_sim --seed N`
uses), ready for `trainer fit DIR/train --test DIR/test --out ...`. `--gain`
is the board's front-end gain (one of `hal_sim.emg.GAIN_STEPS`), set at
fitting: `python -m hal_sim.fitting --subject N` prints the subject's.
"""

import argparse
import os
import sys

import numpy as np

from device import config
from hal_sim import emg as emg_mod
from host import prompts
from hal_sim.emg import SimEMG
from hal_sim.scenario import Scenario
from hal_sim.subjects import DEFAULT_SUBJECT, Subject, named

TRAIN_SEED_BASE = 1000
TEST_SEED_BASE = 2000
HOLD_S = 3.0
REST_S = 2.0
REPS = 4


def session_steps(seed, reps=REPS, hold_s=HOLD_S, rest_s=REST_S, class_names=config.CLASS_NAMES,
                  direct=None):
    """[(gesture, seconds)] and [repetition per step] of one prompted session
    (`direct`: gestures per repetition entered from the one before, see
    `host.prompts`; None = its default)."""
    rng = np.random.default_rng(np.random.SeedSequence([0x7EC, int(seed)]))
    active = [c for c in class_names if c != class_names[config.REST]]
    steps, rep_of = [], []
    for r in range(reps):
        order = [active[i] for i in rng.permutation(len(active))]
        for chain in prompts.chains(order, direct):
            steps.append((class_names[config.REST], rest_s))
            steps += [(g, hold_s) for g in chain]
            rep_of += [r] * (1 + len(chain))
    steps.append((class_names[config.REST], rest_s))
    rep_of.append(reps - 1)
    return steps, rep_of


def simulate_recording(seed, subject=DEFAULT_SUBJECT, reps=REPS, hold_s=HOLD_S, rest_s=REST_S,
                       fs=config.FS_HZ, session=None, changes=None, steps=None,
                       donning=None, direct=None, gain=emg_mod.GAIN, effort=None):
    """One simulated session of `subject` (seed, name or Subject) -> trainer
    Recording; `changes` (hal_sim.changes.Changes) applies everyday changes;
    `steps` ([(gesture, s)], [repetition per step]) replaces the prompted session;
    `donning` (another session's seed) keeps that session's electrode placement;
    `direct`: direct gesture changes per repetition (`session_steps`); `gain`:
    the board's front-end gain (V/V, one of `hal_sim.emg.GAIN_STEPS`), written
    into the recording; `effort`: every repetition's effort, or one per elicitation in
    turn (a sequence: several force levels; SimEMG)."""
    from host.recording import Recording
    subj = named(subject)
    if changes is not None:
        subj = changes.apply(subj)
    steps, rep_of = steps or session_steps(seed, reps, hold_s, rest_s, subj.class_names, direct)
    n_direct = sum(1 for (a, _), (b, _) in zip(steps[:-1], steps[1:])
                   if a != subj.class_names[config.REST] and b != subj.class_names[config.REST])
    sc = Scenario(steps, fs=fs, class_names=subj.class_names)
    src = SimEMG(subj, sc, seed=seed, fs=fs, donning=donning, prompted=True, preview=True,  # "next: X"
                 gain=gain, effort=effort)
    x = src.read(sc.samples)
    labels = sc.gesture_at(np.arange(sc.samples))
    return Recording(
        x.astype(np.uint16), fs, labels.astype(np.int8),
        segment_starts=sc.starts, segment_lengths=sc.ends - sc.starts,
        segment_repetition=np.array(rep_of, dtype=np.int64),
        channel_names=subj.channel_names, class_names=subj.class_names,
        adc_bits=emg_mod.ADC_BITS, adc_min=emg_mod.ADC_MIN, adc_max=emg_mod.ADC_MAX,
        gain=src.gain, subject="sim%s" % subj.name,
        session=session if session is not None else "seed%d" % seed,
        extra={"source": "hal_sim.recordings (simulated)",
               "notes": "hal_sim subject %s, session seed %d, %d reps, hold %.2f s, rest %.2f s, "
                        "%d direct gesture changes, front-end gain %d"
                        % (subj.name, seed, len(set(rep_of)), hold_s, rest_s, n_direct, src.gain)})


def write_set(out_dir, subject, seeds, **kw):
    """Simulate one recording per seed into `out_dir`; returns the paths."""
    from host.recording import save_recording
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    for s in seeds:
        rec = simulate_recording(s, subject=subject, **kw)
        p = os.path.join(out_dir, "sim_s%02d_k%04d.npz" % (rec_subject(subject), s))
        save_recording(p, rec)
        paths.append(p)
    return paths


def rec_subject(subject):
    return subject.seed if isinstance(subject, Subject) else int(subject)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m hal_sim.recordings",
                                 description="write simulated EMG recordings for `trainer fit`")
    ap.add_argument("--out", required=True, help="folder; gets train/ and test/ subfolders")
    ap.add_argument("--subject-seed", type=int, default=DEFAULT_SUBJECT, help="simulated subject (default %(default)s)")
    ap.add_argument("--train-sessions", type=int, default=4, help="training sessions (default %(default)s)")
    ap.add_argument("--test-sessions", type=int, default=1, help="test sessions (default %(default)s)")
    ap.add_argument("--reps", type=int, default=REPS, help="repetitions per session (default %(default)s)")
    ap.add_argument("--hold", type=float, default=HOLD_S, help="seconds per gesture (default %(default)s)")
    ap.add_argument("--rest", type=float, default=REST_S, help="seconds of rest before each (default %(default)s)")
    ap.add_argument("--direct", type=int, default=prompts.DIRECT,
                    help="gestures per repetition that follow the one before without rest "
                         "(0..%d, default %%(default)s; 0: rest before every gesture)" % (len(config.CLASS_NAMES) - 2))
    ap.add_argument("--fs", type=int, default=config.FS_HZ,
                    help="sample rate, Hz (default %(default)s; the ESP32 and CircuitPython boards sample at 1000)")
    ap.add_argument("--gain", type=int, default=emg_mod.GAIN,
                    help="front-end gain, V/V (%s; default %%(default)s, the paper's; "
                         "`python -m hal_sim.fitting` fits it)" % ", ".join(map(str, emg_mod.GAIN_STEPS)))
    ap.add_argument("--efforts", default=None, metavar="E,E,...",
                    help="force levels (x the subject's pattern) of the elicitations in turn, e.g. "
                         "0.5,1,1.5 (default: the subject's own effort per repetition)")
    a = ap.parse_args(argv)
    efforts = None
    if a.efforts:
        try:
            efforts = tuple(float(v) for v in a.efforts.split(","))
        except ValueError:
            efforts = ()
        if not efforts or not all(0 < e <= 10 for e in efforts):
            ap.error("--efforts must be comma-separated numbers in (0, 10], got %r" % a.efforts)
    try:
        emg_mod.check_gain(a.gain)
    except ValueError as e:
        ap.error("--gain: %s" % e)
    for name in ("train_sessions", "test_sessions", "reps"):
        if getattr(a, name) < (1 if name != "test_sessions" else 0):
            ap.error("--%s must be >= 1, got %d" % (name.replace("_", "-"), getattr(a, name)))
    if not 500 <= a.fs <= 10000:
        ap.error("--fs must be 500..10000 Hz, got %d" % a.fs)
    if not a.hold > 0 or not a.rest > 0:
        ap.error("--hold and --rest must be > 0 seconds")
    try:
        prompts.direct_count(len(config.CLASS_NAMES) - 1, a.direct)
    except ValueError as e:
        ap.error("--direct: %s" % e)
    kw = dict(reps=a.reps, hold_s=a.hold, rest_s=a.rest, direct=a.direct, gain=a.gain, effort=efforts,
              fs=a.fs)
    subj = Subject.from_seed(a.subject_seed)
    made = write_set(os.path.join(a.out, "train"), subj,
                     [TRAIN_SEED_BASE + k for k in range(1, a.train_sessions + 1)], **kw)
    made += write_set(os.path.join(a.out, "test"), subj,
                      [TEST_SEED_BASE + k for k in range(1, a.test_sessions + 1)], **kw)
    for p in made:
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
