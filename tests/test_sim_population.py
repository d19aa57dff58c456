"""benchmarks/sim_population.py: how the default population is chosen from screened seeds."""

import json
import os
import sys

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks"))

import sim_population as sp  # noqa: E402
import sim_realism as sr  # noqa: E402


def _real():
    """A fake 3DC: every key spans 0..10 over 12 participants, median 5.5 (1.0 for the swap, from 0)."""
    return {k: [float(v) for v in range(12)] if k not in sr.FLOOR_ZERO else [0.1] * 12 for k in sr.KEYS}


def _med(value):
    return {k: value for k in sr.KEYS}


def test_choose_prefers_members_away_from_the_range_ends():
    real = _real()
    tol = {k: 1.0 for k in sr.KEYS}
    noise = {k: 1.0 for k in sr.KEYS}
    # seeds 1-2 sit at the range's low end (0.2 inside), 3-6 in the middle
    med = {1: _med(0.2), 2: _med(0.2), 3: _med(5.0), 4: _med(6.0), 5: _med(5.5), 6: _med(5.2)}
    for m in med.values():
        for k in sr.FLOOR_ZERO:
            m[k] = 0.05
    kept = sorted(med)
    first = sp.slacks(kept[:2], med, real, tol, noise)[0][0]
    pop = sp.choose(kept, 2, med, real, tol, noise)
    assert first < 0.3
    assert set(pop) <= {3, 4, 5, 6}
    assert sp.slacks(pop, med, real, tol, noise)[0][0] > first


def test_slack_is_negative_when_the_median_misses_its_tolerance():
    real = _real()
    tol = {k: 1.0 for k in sr.KEYS}
    noise = {k: 1.0 for k in sr.KEYS}
    med = {1: _med(8.0), 2: _med(8.0), 3: _med(8.0)}      # inside the range, median 8 against 5.5
    for m in med.values():
        for k in sr.FLOOR_ZERO:
            m[k] = 0.05
    score, key = sp.slacks([1, 2, 3], med, real, tol, noise)[0]
    assert score == pytest.approx(1.0 - 2.5)
    assert key in sr.KEYS


def test_session_noise_pools_the_spread_within_candidates():
    runs = {1: [_med(1.0), _med(3.0)], 2: [_med(10.0), _med(10.0), _med(10.0)]}
    noise = sp.session_noise(runs)
    # 1 dof with variance 2, 2 dof with variance 0: pooled variance 2/3
    assert noise["raw_accuracy"] == pytest.approx((2.0 / 3.0) ** 0.5)


@pytest.mark.parametrize("text", ["", "not json\n", json.dumps({"population": [1]}) + "\n"])
def test_screened_file_that_is_not_a_run_is_a_usage_error(tmp_path, capsys, text):
    p = tmp_path / "s.json"
    p.write_text(text)
    assert sp.main(["--screened", str(p), "--candidates", "1-2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--screened" in err[0]


def test_screened_file_without_a_candidate_is_a_usage_error(tmp_path, capsys):
    p = tmp_path / "s.json"
    p.write_text(json.dumps({"candidates": {"1": {"sessions": []}}, "real": _real(), "real_minutes": [0.3]}))
    assert sp.main(["--screened", str(p), "--candidates", "1-2"]) == 2
    assert "no screening for seeds 2" in capsys.readouterr().err


def test_choose_raises_the_next_worst_slack_when_the_worst_cannot_move():
    real = _real()
    tol = {k: 100.0 for k in sr.KEYS}             # medians never bind
    noise = {k: 1.0 for k in sr.KEYS}
    keys = [k for k in sr.KEYS if k not in sr.FLOOR_ZERO]
    med = {s: _med(5.0) for s in (1, 2, 3)}
    for m in med.values():
        for k in sr.FLOOR_ZERO:
            m[k] = 0.05
    for m in med.values():
        m[keys[0]] = 0.5                          # every seed is near one end: the worst slack is fixed
    med[2][keys[1]] = 1.0                         # seed 2 is also near an end on another measure
    pop = sp.choose([1, 2, 3], 2, med, real, tol, noise)
    assert pop == [1, 3]
