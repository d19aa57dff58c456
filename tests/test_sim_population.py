"""The default simulated population (hal_sim/population.py, benchmarks/sim_population.py)."""

import os
import re
import subprocess
import sys
import tempfile

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "benchmarks"))

import sim_population as sp  # noqa: E402
import sim_realism as sr  # noqa: E402
from hal_sim import population, subjects  # noqa: E402


def test_outside_names_the_first_measure_out_of_range():
    ranges = {k: (0.0, 1.0) for k in sr.KEYS}
    inside = {k: 0.5 for k in sr.KEYS}
    assert sp.outside(inside, ranges) is None
    edge = dict(inside, raw_accuracy=1.0, error_later=0.0)      # the ends belong to the range
    assert sp.outside(edge, ranges) is None
    nan = dict(inside, pre_log_dev=float("nan"))                # not measurable: no verdict
    assert sp.outside(nan, ranges) is None
    bad = dict(inside, onset_ramp_ms=1.2, hold_drift_pattern_log=-0.1)
    assert sp.outside(bad, ranges) == ("onset_ramp_ms", 1.2, (0.0, 1.0))


def test_population_module_is_consistent():
    kept, rejected = population.SUBJECTS, population.REJECTED
    assert len(kept) == 12 and len(set(kept)) == 12
    assert not set(kept) & set(rejected)
    # candidates were screened in order from 1 until 12 were kept
    assert sorted(set(kept) | set(rejected)) == list(range(1, max(kept) + 1))
    assert set(population.SCREEN_ACCURACY) == set(kept)
    assert population.TYPICAL == sp.typical(population.SCREEN_ACCURACY)
    assert subjects.DEFAULT_SUBJECTS == kept and subjects.DEFAULT_SUBJECT == population.TYPICAL
    assert set(population.RANGES_3DC) == set(sr.KEYS)
    for why in rejected.values():
        assert why.split()[0] in sr.KEYS and "outside" in why
    # the report's sessions are not screening sessions
    assert 3000 not in population.SCREEN_SEED_BASES


def test_typical_subject_passes_its_first_screening_session_again():
    import torch
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        why, acc = sp.screen(population.TYPICAL, population.RANGES_3DC, tmp, bases=population.SCREEN_SEED_BASES[:1])
    assert why is None, why
    assert 0.0 < acc <= 1.0


def test_a_rejection_reproduces():
    """The first candidate rejected in the first screening session is rejected
    again, on the same measure and (within 2 %: torch's float kernels round
    differently on other CPUs) the same value."""
    import torch
    torch.set_num_threads(1)
    base = population.SCREEN_SEED_BASES[0]
    seed, why = min((s, w) for s, w in population.REJECTED.items() if w.endswith("(screen %d)" % base))
    with tempfile.TemporaryDirectory() as tmp:
        again, _ = sp.screen(seed, population.RANGES_3DC, tmp, bases=(base,))
    assert again is not None, why
    name, value = why.split()[:2]
    name2, value2 = again.split()[:2]
    assert name2 == name and abs(float(value2) - float(value)) <= 0.02 * abs(float(value)), (why, again)


@pytest.mark.parametrize("args", (["--candidates", "x"], ["--size", "0"], ["--real-json", "/nonexistent.json"]))
def test_bad_command_line_is_one_line(args):
    r = subprocess.run([sys.executable, os.path.join(ROOT, "benchmarks", "sim_population.py")] + args,
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and re.match("sim_population: error", r.stderr)
