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
    ranges = {k: (0.1, 1.0) for k in sr.KEYS}
    inside = {k: 0.5 for k in sr.KEYS}
    assert sp.outside(inside, ranges) is None
    edge = dict(inside, raw_accuracy=1.0, error_later=0.1)      # the ends belong to the range
    assert sp.outside(edge, ranges) is None
    nan = dict(inside, pre_log_dev=None)                        # not measurable: no verdict
    assert sp.outside(nan, ranges) is None
    bad = dict(inside, onset_ramp_ms=1.2, hold_drift_pattern_log=-0.1)
    assert sp.outside(bad, ranges) == ("onset_ramp_ms", 1.2, (0.1, 1.0))


def test_margin_shrinks_the_range_except_at_a_floor_of_zero():
    ranges = {k: (0.1, 1.0) for k in sr.KEYS}
    ranges["rest_false_onsets_per_min"] = (0.0, 20.0)
    margin = {k: 0.05 for k in sr.KEYS}
    margin["rest_false_onsets_per_min"] = 5.0
    v = {k: 0.5 for k in sr.KEYS}
    v["rest_false_onsets_per_min"] = 0.0                        # no onsets is inside
    assert sp.outside(v, ranges, margin) is None
    assert sp.outside(dict(v, rest_false_onsets_per_min=16.0), ranges, margin)[0] == "rest_false_onsets_per_min"
    k, val, (lo, hi) = sp.outside(dict(v, raw_accuracy=0.97), ranges, margin)
    assert (k, val) == ("raw_accuracy", 0.97) and abs(lo - 0.15) < 1e-12 and abs(hi - 0.95) < 1e-12
    assert sp.outside(dict(v, raw_accuracy=0.12), ranges, margin)[0] == "raw_accuracy"


def test_session_sd_select_and_typical_on_made_up_sessions():
    base = {k: 0.5 for k in sr.KEYS}
    sessions = {1: {"a": dict(base, raw_accuracy=0.90), "b": dict(base, raw_accuracy=0.94)},   # mean 0.92
                2: {"a": dict(base, raw_accuracy=0.50), "b": dict(base, raw_accuracy=0.54)},   # mean 0.52
                3: {"a": dict(base, raw_accuracy=0.80), "b": dict(base, raw_accuracy=0.84, pre_log_dev=None)}}
    sd = sp.session_sd(sessions)
    assert abs(sd["raw_accuracy"] - (3 * 2 * 0.02 ** 2 / 3) ** 0.5) < 1e-12
    assert sd["onset_ramp_ms"] == 0.0
    ranges = {k: (0.0, 1.0) for k in sr.KEYS}
    ranges["raw_accuracy"] = (0.55, 1.0)
    margin = sp.margins(ranges, sd)
    assert abs(margin["raw_accuracy"] - sp.MARGIN_SD * sd["raw_accuracy"]) < 1e-12
    kept, rejected = sp.select(sessions, 5, ranges, margin)
    assert list(kept) == [1, 3] and kept[1] == 0.92 and kept[3] == 0.82
    assert list(rejected) == [2] and rejected[2].startswith("raw_accuracy 0.52 outside")
    assert sp.select(sessions, 1, ranges, margin)[0] == {1: 0.92}       # the first `size` in order
    assert sp.typical(kept) == 3 and sp.typical({1: 0.9, 2: 0.8, 3: 0.95}) == 1


def test_population_module_is_consistent():
    kept, rejected = population.SUBJECTS, population.REJECTED
    assert len(kept) == 12 and len(set(kept)) == 12
    assert not set(kept) & set(rejected)
    # candidates were taken in order from 1 until 12 were kept
    assert sorted(set(kept) | set(rejected)) == list(range(1, max(kept) + 1))
    assert set(population.SCREEN_ACCURACY) == set(kept)
    assert population.TYPICAL == sp.typical(population.SCREEN_ACCURACY)
    assert subjects.DEFAULT_SUBJECTS == kept and subjects.DEFAULT_SUBJECT == population.TYPICAL
    assert set(population.RANGES_3DC) == set(population.MARGIN) == set(sr.KEYS)
    assert population.MARGIN == {k: round(v, 5) for k, v in sp.margins(population.RANGES_3DC,
                                                                       population.SESSION_SD).items()}
    for why in rejected.values():
        assert why.split()[0] in sr.KEYS and "outside" in why
    # the report's sessions are not screening sessions
    assert 3000 not in population.SCREEN_SEED_BASES


def test_typical_subject_screens_as_recorded():
    """The typical subject's screening sessions again give its recorded mean
    accuracy (within 1 point: torch's float kernels round differently on
    other CPUs) and lie inside the shrunk ranges."""
    import torch
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        per = {b: sp.session_values(population.TYPICAL, b, tmp) for b in population.SCREEN_SEED_BASES}
    mv = sp.mean_values(per)
    assert abs(mv["raw_accuracy"] - population.SCREEN_ACCURACY[population.TYPICAL]) <= 0.01
    assert sp.outside(mv, population.RANGES_3DC, population.MARGIN) is None


@pytest.mark.parametrize("args", (["--candidates", "x"], ["--size", "0"], ["--jobs", "0"],
                                  ["--real-json", "/nonexistent.json"]))
def test_bad_command_line_is_one_line(args):
    r = subprocess.run([sys.executable, os.path.join(ROOT, "benchmarks", "sim_population.py")] + args,
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and re.match("sim_population: error", r.stderr)
