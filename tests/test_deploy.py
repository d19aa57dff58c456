"""Board profiles (boards/profiles.py) and `python -m boards.build BOARD`:
every board's file set, the README's build lines, weights a board cannot
run refused, the trees boot with their default weights."""

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from boards import build, profiles
from mpy import micropython_exe

ROOT = Path(__file__).resolve().parent.parent
STANDINS = ROOT / "tests" / "standins"


def _pins_fs(hal):
    return int(re.search(r"^FS_HZ = (\d+)", (ROOT / "boards" / hal / "pins.py").read_text(), re.M).group(1))


def _pins_channels(hal):
    m = re.search(r"^EMG_(?:ADC_)?PINS = \(([^)]*)\)", (ROOT / "boards" / hal / "pins.py").read_text(), re.M)
    return len([x for x in m.group(1).split(",") if x.strip()])


@pytest.mark.parametrize("name", profiles.HARDWARE)
def test_profile_matches_its_pin_map_and_default_weights(name):
    p = profiles.PROFILES[name]
    assert p["fs_hz"] == _pins_fs(p["hal"]) == build.HAL_FS_HZ[p["hal"]]
    assert p["channels"] == _pins_channels(p["hal"])
    m = build.load_weights_file(ROOT / p["weights"])
    assert profiles.problems(name, m.fs, m.channels, m.adc_min, m.adc_max) == []
    # the default weights of every board fit it (the shipped 2 kHz module does not fit a 1 kHz board)
    assert name in profiles.fitting(m.fs, m.channels, m.adc_min, m.adc_max)


def test_profiles_refuse_what_a_board_cannot_run():
    assert profiles.problems("esp32", 2000, 3, 0, 4095) == ["trained at 2000 Hz, the board samples at 1000 Hz"]
    assert "reads 10 EMG channels" in profiles.problems("pico", 2000, 10, 0, 4095)[0]
    assert "ADC counts -32768..32767" in profiles.problems("pico", 2000, 3, -32768, 32767)[0]
    assert profiles.fitting(2000, 3, 0, 4095) == ["pico", "pico2", "pico2-riscv", "sim"]
    assert profiles.fitting(1000, 3, 0, 4095) == ["esp32", "esp32c3", "feather-m4", "sim"]
    with pytest.raises(ValueError, match="unknown board"):
        profiles.get("uno")


def _readme_build_lines():
    out = []
    for ln in (ROOT / "README.md").read_text().splitlines():
        s = ln.strip().split("  #")[0].strip()
        if ln.startswith("    ") and s.startswith("python -m boards.build "):
            out.append(s)
    return out


README_LINES = {shlex.split(s)[3]: s for s in _readme_build_lines() if "--weights my_weights.py" not in s}


def test_readme_has_a_build_line_per_board():
    assert set(profiles.HARDWARE) <= set(README_LINES), _readme_build_lines()
    assert set(README_LINES) <= set(profiles.HARDWARE) | {"package-json"}    # (package-json: test_boards)


def _names(out):
    return {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}


@pytest.mark.parametrize("name", profiles.HARDWARE)
def test_readme_build_line_writes_the_board_file_set(name, tmp_path, capsys):
    """The README's `python -m boards.build NAME` line, as written (--out moved to tmp)."""
    args = shlex.split(README_LINES[name])[3:]
    out = tmp_path / name
    if "--out" in args:
        args[args.index("--out") + 1] = str(out)
    else:
        args += ["--out", str(out)]
    assert build.main(args) == 0, capsys.readouterr().err
    text = capsys.readouterr().out
    p = profiles.PROFILES[name]
    names = _names(out)
    asm = {n for n in names if "_asm." in n}
    viper = {n for n in names if "_viper." in n}
    if p["runtime"] == "circuitpython":
        assert {"code.py", "boot.py", "device/trained/weights.py", "boards/circuitpython/hal.py"} <= names
        assert not asm and not viper and not any(n.endswith(".mpy") for n in names)
        assert (out / "device" / "trained" / "weights.py").read_bytes() == (ROOT / p["weights"]).read_bytes()
    else:
        assert "main.py" in names and "device/trained/weights.mpy" in names and "device/app.mpy" in names
        assert all(n.endswith(".mpy") for n in names - {"main.py"})
        assert viper
        # inline Thumb only where it compiles: ARM (elsewhere device.dsp.kernels uses the viper twins)
        assert bool(asm) == (p["arch"] in profiles.THUMB_ARCHS), asm
        assert (out / "device" / "app.mpy").read_bytes()[:2] == b"M\x06"
    assert not any(n.startswith("host/protocol") or n.startswith("device/link/link_main") for n in names)
    assert not any(n.startswith("device/trained/weights_1k") for n in names)
    if p["fs_hz"] == 1000:
        assert not any(n.startswith("device/trained/weights_fd") for n in names)   # a 2 kHz module
    total = sum((out / n).stat().st_size for n in names)
    assert "total %d bytes" % total in text and str(p["flash_bytes"]) in text
    for n in names:
        assert n in text                                   # every file is listed
    assert total < p["flash_bytes"]
    if name == "feather-m4":                               # the .py tree boots with its weights
        r = _boot(out, "circuitpython", tmp_path)
        assert r.returncode == 0, r.stderr
        assert "BOOT 1000 1000" in r.stdout


def test_build_refuses_weights_the_board_cannot_run(tmp_path, capsys):
    out = tmp_path / "esp32"
    assert build.main(["esp32", "--weights", str(ROOT / "device" / "trained" / "weights.py"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "2000 Hz" in err[0] and "1000 Hz" in err[0] and "--board esp32" in err[0]
    assert not out.exists()


@pytest.mark.parametrize("bad,expect", [("missing.py", "no such file"), ("syntax.py", "not a weights module"),
                                        ("edited.py", "checksum mismatch")])
def test_build_bad_weights_is_one_line_naming_the_file(bad, expect, tmp_path, capsys):
    (tmp_path / "syntax.py").write_text("N_IN = (\n")
    (tmp_path / "edited.py").write_text((ROOT / "device" / "trained" / "weights.py").read_text().replace(
        "HOP = 64", "HOP = 32"))
    w = tmp_path / bad
    assert build.main(["pico", "--weights", str(w), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and expect in err[0] and str(w) in err[0], err


def test_build_without_mpy_cross_names_the_extra(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "mpy_cross", None)      # `import mpy_cross` fails
    monkeypatch.setattr(build, "_EXE", [])
    monkeypatch.setattr(sys, "executable", str(tmp_path / "nowhere" / "python"))
    monkeypatch.setenv("PATH", str(tmp_path))
    assert build.main(["pico", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "install myohand[board]" in err[0] and "mpy-cross" in err[0]


def test_simulator_profile_needs_no_build(capsys):
    assert "sim" not in profiles.HARDWARE
    with pytest.raises(build.BuildError, match="hal_sim"):
        build.build("sim")


BOOT = """
PREFIX
from device.model import load_model
import device.trained.weights as w
from device.app import App
from boards.HAL.hal import CLS
hal = CLS()
app = App(hal, load_model(w))
print("BOOT", hal.fs, app.model.fs)
"""
HAL_CLASS = {"pico": "PicoHAL", "esp32": "Esp32HAL", "circuitpython": "CircuitPythonHAL"}
PREFIX = {"pico": 'import machine\nmachine.configure("rp2")', "esp32": 'import machine\nmachine.configure("esp32")',
          "circuitpython": ""}


def _boot(tree, hal, cwd):
    code = BOOT.replace("PREFIX", PREFIX[hal]).replace("HAL", hal).replace("CLS", HAL_CLASS[hal])
    env = {"MICROPYPATH": "%s:%s" % (STANDINS, tree), "PATH": "/usr/bin:/bin"}
    return subprocess.run([micropython_exe(), "-c", code], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=120)


@pytest.mark.parametrize("hal", build.BOARDS)
def test_mip_tree_boots_with_its_default_weights(hal, tmp_path):
    """What `mpremote mip install boards/HAL/package.json` puts on a board
    starts the App: its default weights are trained at the HAL's rate (the
    2 kHz module on a 1 kHz ESP32 / CircuitPython board could not start)."""
    from mpremote import mip
    from test_boards import _DirTransport
    mip._install_json(_DirTransport(tmp_path), str(ROOT / "boards" / hal / "package.json"),
                      mip._PACKAGE_INDEX, "/lib", None, False)
    r = _boot(tmp_path / "lib", hal, tmp_path)
    assert r.returncode == 0, r.stderr
    fs = build.HAL_FS_HZ[hal]
    assert "BOOT %d %d" % (fs, fs) in r.stdout
