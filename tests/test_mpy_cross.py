"""Every device/ and boards/ file compiles with mpy-cross: as bytecode, and
files with native/viper code for every target architecture."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MPY_CROSS = Path(sys.executable).parent / "mpy-cross"
FILES = sorted(p for d in ("device", "boards") for p in (ROOT / d).rglob("*.py"))
ARCHS = ("armv6m", "armv7m", "armv7emsp", "xtensawin", "rv32imc", "x64")


THUMB = ("armv6m", "armv7m", "armv7emsp")


def is_native(path):
    text = path.read_text()
    return (path.name.endswith(("_viper.py", "_asm.py")) or "@micropython.viper" in text
            or "@micropython.native" in text or "@micropython.asm_thumb" in text)


def is_thumb_asm(path):
    return "@micropython.asm_thumb" in path.read_text()


def compile_(path, tmp_path, *args):
    out = tmp_path / (path.stem + ".mpy")
    r = subprocess.run([str(MPY_CROSS), *args, "-o", str(out), str(path)], capture_output=True, text=True)
    assert r.returncode == 0, "%s %s:\n%s" % (path.relative_to(ROOT), " ".join(args), r.stderr)
    assert out.stat().st_size > 0
    return out


def test_files_found():
    names = {p.relative_to(ROOT).as_posix() for p in FILES}
    for want in ("device/app.py", "device/hand/control.py", "device/hand/servo.py", "device/hand/tactile.py",
                 "boards/pico/hal.py", "boards/esp32/hal.py", "boards/circuitpython/hal.py"):
        assert want in names
    assert any(is_native(p) for p in FILES)


@pytest.mark.parametrize("path", [p for p in FILES if not is_native(p)],
                         ids=lambda p: p.relative_to(ROOT).as_posix())
def test_bytecode(path, tmp_path):
    out = compile_(path, tmp_path).read_bytes()
    assert out[:2] == b"M\x06" and out[2] >> 2 == 0      # mpy v6, no native arch


NATIVE = [p for p in FILES if is_native(p)]


@pytest.mark.parametrize("arch", ARCHS)
@pytest.mark.parametrize("path", NATIVE, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_native_per_arch(path, arch, tmp_path):
    if is_thumb_asm(path) and arch not in THUMB:
        # inline Thumb assembly exists only for ARM; elsewhere kernels.py falls back
        r = subprocess.run([str(MPY_CROSS), "-march=" + arch, "-o", str(tmp_path / "x.mpy"), str(path)],
                           capture_output=True, text=True)
        assert r.returncode != 0 and "SyntaxError" in r.stderr
        return
    out = compile_(path, tmp_path, "-march=" + arch).read_bytes()
    assert out[:2] == b"M\x06" and out[2] >> 2 != 0      # native code for that arch


def test_mpy_runs_under_micropython(tmp_path):
    # the x64 build of the control modules imports and behaves like the source
    pkg = tmp_path / "device"
    pkg.mkdir()
    for name in ("__init__", "config", "hand_config", "hand/__init__", "hand/control", "hand/decision",
                 "hand/servo", "hand/tactile"):
        (pkg / name).parent.mkdir(exist_ok=True)
        r = subprocess.run([str(MPY_CROSS), "-march=x64", "-o", str(pkg / (name + ".mpy")),
                            str(ROOT / "device" / (name + ".py"))], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
    code = ("import device.hand.control as c\nprint(c.__file__)\n"
            "s = c.Smoother(5, 0, 5, 3, 0)\nprint([s.step(k, 16000) for k in (2, 2, 2, 0, 0, 0)])")
    from mpy import micropython_exe
    r = subprocess.run([micropython_exe(), "-c", code], capture_output=True, text=True,
                       env={"MICROPYPATH": str(tmp_path)}, cwd=tmp_path, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[0].endswith(".mpy")
    assert r.stdout.strip().endswith("[0, 0, 2, 2, 2, 0]")
