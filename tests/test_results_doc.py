"""docs/results.md is what benchmarks/readme_figures.py renders from its stored
outputs (docs/results/SECTION.json), and the cheap sections' deterministic
figures are what their commands print today. The expensive sections (3DC,
mcu, the soak...) are checked through their stored outputs only: rerun them
with `python benchmarks/readme_figures.py --only SECTION --write`."""

import argparse
import copy
import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
RERUN = "rerun: python benchmarks/readme_figures.py --only %s --write"


def _figures():
    spec = importlib.util.spec_from_file_location("readme_figures", ROOT / "benchmarks" / "readme_figures.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_results_md_is_the_rendering_of_the_stored_outputs():
    rf = _figures()
    want = rf.render_all(rf.stored())
    have = (ROOT / "docs" / "results.md").read_text()
    assert have == want, "docs/results.md differs from its stored outputs: python benchmarks/readme_figures.py --render"


def test_every_stored_output_names_its_section_command_and_date():
    rf = _figures()
    recs = rf.stored()
    assert set(rf.CHEAP) <= set(recs)
    for name, rec in recs.items():
        assert rec["section"] == name and rec["command"] == rf.SECTIONS[name][1], (name, RERUN % name)
        assert re.fullmatch(r"\d{4}-\d\d-\d\d", rec["date"]) and rec["commit"], name
    for name in recs:                                  # the command and date stand above each table
        head = "## %s\n\n`%s` (run %s, commit " % (rf.SECTIONS[name][0], recs[name]["command"], recs[name]["date"])
        assert head in (ROOT / "docs" / "results.md").read_text(), name


def test_a_changed_figure_changes_the_document():
    rf = _figures()
    recs = rf.stored()
    changed = copy.deepcopy(recs)
    changed["sim1"]["data"]["decision_accuracy"] += 0.01
    assert rf.render_all(changed) != rf.render_all(recs)


def _deterministic(name, data):
    """The part of a section's data that does not depend on the machine's load."""
    return data["budget"] if name == "link" else data


@pytest.mark.parametrize("name", ["sim1", "link", "builds"])
def test_cheap_sections_still_print_the_stored_figures(name):
    rf = _figures()
    assert name in rf.CHEAP
    if name == "builds":
        pytest.importorskip("mpy_cross")
    rec = rf.stored()[name]
    a = argparse.Namespace(runs=1, participants="1-12", data=rf.DATA)
    now = rf.SECTIONS[name][2](a)
    assert _deterministic(name, now) == _deterministic(name, rec["data"]), RERUN % name
