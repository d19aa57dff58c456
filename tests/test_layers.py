"""device/'s layers import one way. Every import statement of every module
under device/ (functions' own imports included) is parsed; each module has a
layer (its sub-package, or TOP's entry for a module at device/), and a layer
imports only the layers MAY_IMPORT lists. Nothing under device/ imports the
desktop packages. The fast twins (`*_viper.py`, `*_asm.py`) sit next to the
definition they mirror, and every sub-package has an empty __init__.py (what
MicroPython needs; empty, so it costs a board no bytecode)."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DEVICE = ROOT / "device"

# layer of each module at device/ itself (a module in device/<pkg>/ is in layer <pkg>)
TOP = {
    "config": "base", "hal": "base", "ticks": "base", "ringbuf": "base", "crc": "base",
    "hand_config": "base", "hand_config_check": "base",
    "model": "model", "model_arrays": "model", "model_blocks": "model", "model_plausible": "model",
    "model_check": "model", "model_fields": "model", "model_quality": "model",
    "app": "app", "app_init": "app", "app_start": "app",
    "board_main": "boot", "board_boot": "boot",
}
# layer -> the layers its modules may import (bottom to top)
MAY_IMPORT = {
    "base": {"base"},
    "trained": set(),                                   # generated data: imports nothing
    "dsp": {"dsp", "base"},
    "hand": {"hand", "base"},
    "safety": {"safety", "hand", "base"},               # the posture store reads the servo slew step
    "model": {"model", "dsp", "safety", "base"},        # the weights validator checks their limits
    "app": {"app", "model", "dsp", "hand", "safety", "trained", "base"},
    "link": {"link", "app", "model", "hand", "safety", "trained", "base"},
    "boot": {"boot", "link", "app", "model", "dsp", "hand", "safety", "trained", "base"},
}
DESKTOP = ("host", "hal_sim", "trainer", "boards", "benchmarks", "tests")


def sources(root=DEVICE):
    """{dotted module name: source} of every module under `root` (device/)."""
    out = {}
    for p in sorted(root.rglob("*.py")):
        if "__pycache__" in p.parts:
            continue
        rel = p.relative_to(root.parent).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        out[".".join(parts)] = p.read_text()
    return out


def layer(name, packages):
    """Layer of module (or package) `name` ("device.x" or "device.pkg.x"), None if unknown."""
    parts = name.split(".")
    if len(parts) >= 2 and parts[1] in packages:
        return parts[1]
    if len(parts) == 2:
        return TOP.get(parts[1])
    return None


def imports(name, src, modules):
    """Absolute names of what module `name` imports (`from device.pkg import m`
    names module device.pkg.m when that is a module, else device.pkg)."""
    out = []
    for node in ast.walk(ast.parse(src, name)):
        if isinstance(node, ast.Import):
            out.extend(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:          # relative: from the package (a package's own __init__ is one)
                parts = name.split(".")
                is_pkg = any(m.startswith(name + ".") for m in modules)
                base = parts[:len(parts) - node.level + (1 if is_pkg else 0)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            for a in node.names:
                sub = "%s.%s" % (mod, a.name)
                out.append(sub if sub in modules else mod)
    return out


def violations(mods):
    """Lines naming every import that breaks the layering, for {name: source}."""
    packages = {n.split(".")[1] for n in mods if n.count(".") == 1 and any(m.startswith(n + ".") for m in mods)}
    bad = []
    for name, src in sorted(mods.items()):
        if name == "device":
            continue
        me = layer(name, packages)
        if me is None:
            bad.append("%s: no layer (put it in a sub-package or give it one in TOP)" % name)
            continue
        for target in imports(name, src, mods):
            top = target.split(".")[0]
            if top in DESKTOP:
                bad.append("%s imports %s (desktop code)" % (name, target))
            elif top == "device" and target != "device":
                other = layer(target, packages)
                if other is None:
                    bad.append("%s imports %s (no such device module)" % (name, target))
                elif other not in MAY_IMPORT[me]:
                    bad.append("%s (%s) imports %s (%s)" % (name, me, target, other))
    return bad


def test_device_imports_follow_the_layers():
    mods = sources()
    assert len(mods) > 40 and any(n.startswith("device.dsp.") for n in mods), sorted(mods)
    assert violations(mods) == []


@pytest.mark.parametrize("layer_name,src,expect", [
    ("dsp", "from device.link import frames\n", "device.dsp.x (dsp) imports device.link.frames (link)"),
    ("safety", "def f():\n    from device.link.frames import crc32_into\n",
     "device.safety.x (safety) imports device.link.frames (link)"),
    ("hand", "import device.safety.watchdog\n", "device.hand.x (hand) imports device.safety.watchdog (safety)"),
    ("trained", "from device import config\n", "device.trained.x (trained) imports device.config (base)"),
    ("link", "from host import protocol\n", "device.link.x imports host (desktop code)"),
    ("app", "from device.link import board_loop\n", "device.app (app) imports device.link.board_loop (link)"),
])
def test_a_wrong_way_import_is_named(layer_name, src, expect):
    mods = sources()
    name = "device.app" if layer_name == "app" else "device.%s.x" % layer_name
    mods[name] = src
    assert expect in violations(mods)


def test_an_unplaced_module_is_named():
    mods = sources()
    mods["device.newthing"] = ""
    assert "device.newthing: no layer (put it in a sub-package or give it one in TOP)" in violations(mods)


def test_each_fast_twin_sits_next_to_its_definition():
    twins = [p for p in DEVICE.rglob("*.py") if p.stem.endswith(("_viper", "_asm"))]
    assert len(twins) >= 10
    assert lonely_twins(twins) == []
    assert lonely_twins([DEVICE / "dsp" / "features_xx_viper.py"]) == ["device/dsp/features_xx_viper.py"]


def lonely_twins(twins):
    """Twins with no definition beside them: x_viper.py / x_asm.py (or x_part_viper.py) need x.py."""
    out = []
    for p in twins:
        stem = p.stem.rsplit("_", 1)[0]
        while not (p.parent / (stem + ".py")).is_file() and "_" in stem:
            stem = stem.rsplit("_", 1)[0]
        if not (p.parent / (stem + ".py")).is_file():
            out.append(p.relative_to(ROOT).as_posix())
    return out


def test_every_sub_package_has_an_empty_init():
    pkgs = [d for d in DEVICE.iterdir() if d.is_dir() and d.name != "__pycache__"]
    assert {d.name for d in pkgs} >= {"dsp", "hand", "safety", "link", "trained"}
    assert {d.name: (d / "__init__.py").read_text() if (d / "__init__.py").exists() else None
            for d in pkgs} == {d.name: "" for d in pkgs}
    assert all(d.name in MAY_IMPORT for d in pkgs)
