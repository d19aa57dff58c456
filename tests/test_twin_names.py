"""The fast twins' named slots and codes (`_NAME = const(n)` in a `*_viper.py` /
`*_asm.py`) have the values of the definition's NAME, so the two cannot drift.
Both files are parsed (the twins import only on MicroPython)."""

import ast
from pathlib import Path

import pytest

DEVICE = Path(__file__).resolve().parent.parent / "device"
# twin -> its definition module (the module whose constants it mirrors)
TWINS = {
    "safety/quality_viper.py": "safety/quality.py",
    "safety/quality_asm.py": "safety/quality.py",
}


def consts(path):
    """{name: int} of the module-level `NAME = const(n)` / `NAME = n` of `path`."""
    out = {}
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
            v = node.value
            if isinstance(v, ast.Call) and getattr(v.func, "id", None) == "const":
                v = v.args[0]
            if isinstance(v, ast.Constant) and isinstance(v.value, int):
                out[node.targets[0].id] = v.value
    return out


def mismatches(twin, definition):
    """Lines naming each twin `_NAME` that the definition lacks or gives another value."""
    mine, theirs = consts(twin), consts(definition)
    bad = []
    for name, v in sorted(mine.items()):
        if not name.startswith("_"):
            continue
        want = theirs.get(name[1:])
        if want != v:
            bad.append("%s: %s = %r, %s has %r" % (twin.name, name, v, definition.name, want))
    return bad


@pytest.mark.parametrize("twin,definition", sorted(TWINS.items()))
def test_the_twins_names_have_the_definitions_values(twin, definition):
    t, d = DEVICE / twin, DEVICE / definition
    named = [n for n in consts(t) if n.startswith("_") and n[1:] in consts(d)]
    assert len(named) >= 10, named
    assert mismatches(t, d) == []


def test_a_drifted_name_is_named(tmp_path):
    t = tmp_path / "quality_viper.py"
    t.write_text((DEVICE / "safety" / "quality_viper.py").read_text().replace(
        "_S_MEAN = const(4)", "_S_MEAN = const(5)").replace("_J_HN = const(1)", "_J_HNX = const(1)"))
    assert mismatches(t, DEVICE / "safety" / "quality.py") == [
        "quality_viper.py: _J_HNX = 1, quality.py has None",
        "quality_viper.py: _S_MEAN = 5, quality.py has 4"]
