"""benchmarks/house.py's own logic (the counting, not the tree it counts)."""

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _house():
    spec = importlib.util.spec_from_file_location("house", ROOT / "benchmarks" / "house.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


DUP_OUTPUT = """\
5 pairs of places (9 files read), each sharing runs of 6 or more identical or same-shape lines
D1 device/trained/weights.py:3-70 ~ tests/standins/weights_plausible.py:3-70
D2 device/a.py:44-59 ~ device/b.py:33-48 shape (+16 more runs)
D3 tests/x.py:1-9 ~ tests/y.py:4-12
D4 hal_sim/hal.py:10-20 ~ trainer/fit.py:5-15 shape boilerplate
D5 testsuite/a.py:1-7 ~ device/c.py:2-8
(+3 more pairs)
left out: 7 runs of 6 lines that stand in more than 8 places each (too common to list)
"""


def test_duplicate_rows_count_only_pairs_with_both_sides_outside_tests():
    h = _house()
    both, rows, more = h.outside_test_pairs(DUP_OUTPUT)
    assert (both, rows, more) == (3, 5, 3)          # D2, D4 and D5 ("testsuite/" is not tests/)
    assert h.outside_test_pairs("no duplicates (4 files read)") == (0, 0, 0)


def test_modules_over_the_limit_longest_first(tmp_path):
    h = _house()
    (tmp_path / "a.py").write_text("x = 1\n" * 301)
    (tmp_path / "b.py").write_text("x = 1\n" * 300)           # at the limit: not over
    (tmp_path / "c.py").write_text("x = 1\n" * 450)
    sizes = h.module_sizes(["a.py", "b.py", "c.py"], root=str(tmp_path))
    assert sizes == {"a.py": 301, "b.py": 300, "c.py": 450}
    assert h.over(sizes) == ["c.py", "a.py"]
    s = h.summary(168, sizes, None, False)
    assert s == {"readme_lines": 168, "largest_module_lines": 450, "modules_over_300": 2,
                 "duplicate_pairs": None, "layering_ok": False}
    assert json.loads(json.dumps(s))["duplicate_pairs"] is None    # printed as null


def test_tests_folder_is_excluded_from_modules(tmp_path):
    h = _house()
    assert h.in_tests("tests/test_app.py") and h.in_tests("tests/standins/w.py")
    assert not h.in_tests("device/tests.py") and not h.in_tests("testsuite/a.py")


def test_without_the_detector_the_count_is_null_and_says_so(monkeypatch):
    h = _house()
    monkeypatch.setattr(h.shutil, "which", lambda name: None)
    pairs, note = h.duplicates()
    assert pairs is None and "not on PATH" in note


def test_a_cli_mistake_is_one_line_and_status_2(capsys):
    assert _house().main(["--bogus"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("benchmarks/house.py: error:")
