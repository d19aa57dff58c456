"""Run code inside a real MicroPython interpreter: the unix port (x86-64 or
i386) as a subprocess, or the firmware of an emulated 32-bit Cortex-M board.

`run_micropython(code)` runs on the x86-64 unix port, or, inside a test marked
`@pytest.mark.mcu`, on that test's target (see tests/conftest.py): the same test
body then runs once per target in `TARGETS`:

  unix-x64        the pip `micropython` (63-bit small ints, 64-bit viper words)
  unix-i386       the unix port built 32-bit (kit bin/micropython-unix-i386): 31-bit
                  small ints, 32-bit viper words, files and stdin
  microbit-py     Cortex-M0 (armv6m, the RP2040's instruction set), device/ as .py
  microbit-mpy    same, device/ precompiled by mpy-cross -march=armv6m
  mps2-an385-py   Cortex-M3 (armv7m), .py
  mps2-an385-mpy  same, -march=armv7m

The boards come from the mcu-emu kit (`../shared/tools/mcu-emu` from the repo
root, or $MCU_EMU_DIR) under qemu-system-arm: no files, no stdin, 143 KB heap.
On a board the repo's device/ and boards/ packages, host.protocol (and every `extra_path`
folder) are mounted read-only as a ROMFS image; one boot per call.
"""

import atexit
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
KIT = Path(os.environ.get("MCU_EMU_DIR") or (ROOT.parent / "shared" / "tools" / "mcu-emu")).resolve()

UNIX = ("unix-x64", "unix-i386")
BOARDS = ("microbit-py", "microbit-mpy", "mps2-an385-py", "mps2-an385-mpy")
TARGETS = UNIX + BOARDS
MPY_BOARDS = ("microbit-mpy", "mps2-an385-mpy")     # boards with device/ precompiled (as shipped)
MARCH = {"microbit": "armv6m", "mps2-an385": "armv7m"}

_current = "unix-x64"       # set per test by tests/conftest.py for `mcu` tests


def micropython_exe():
    """Path of the `micropython` console script (installed by the `micropython` extra)."""
    exe = shutil.which("micropython", path=os.path.dirname(sys.executable) + os.pathsep + os.environ.get("PATH", ""))
    if exe is None:
        raise RuntimeError("micropython not found: pip install -e '.[test]'")
    return exe


def mpy_env(extra_path=()):
    env = dict(os.environ)
    env["MICROPYPATH"] = os.pathsep.join([*map(str, extra_path), str(ROOT), ".frozen"])
    return env


def unavailable(target):
    """Why `target` cannot run here (a sentence), or None if it can."""
    if target == "unix-x64":
        return None
    if not (KIT / "run.py").is_file():
        return "mcu-emu kit not found at %s (set MCU_EMU_DIR)" % KIT
    if target == "unix-i386":
        try:
            r = subprocess.run([str(KIT / "bin" / "micropython-unix-i386"), "-c", "pass"],
                               capture_output=True, timeout=30)
        except OSError as e:
            return "i386 micropython does not start (%s; apt-get install libc6-i386)" % e
        return None if r.returncode == 0 else "i386 micropython does not start (apt-get install libc6-i386)"
    if shutil.which(os.environ.get("QEMU", "qemu-system-arm")) is None:
        return "qemu-system-arm not installed (apt-get install qemu-system-arm)"
    return None


def kernel_impls(target):
    """Names in `device.dsp.kernels.IMPLS` on `target`: the pure-Python and viper
    kernels everywhere, plus the inline-Thumb ("asm") set on the ARM boards."""
    base = {"python", "viper"}
    return base if target in UNIX else base | {"asm"}


def board_of(target):
    """(board name, mpy?) of a board target."""
    board, kind = target.rsplit("-", 1)
    return board, kind == "mpy"


_tmp = []


def _tmpdir(prefix):
    d = tempfile.mkdtemp(prefix=prefix)
    _tmp.append(d)
    return Path(d)


@atexit.register
def _cleanup():
    for d in _tmp:
        shutil.rmtree(d, ignore_errors=True)


def _copy_tree(src, dst, march):
    """Copy the .py files of `src` to `dst`, compiled to .mpy for `march` (or as .py if None)."""
    for path in sorted(Path(src).rglob("*.py")):
        if "__pycache__" in path.parts:
            continue
        rel = path.relative_to(src)
        out = dst / rel
        out.parent.mkdir(parents=True, exist_ok=True)
        if march is None:
            shutil.copyfile(path, out)
        else:
            r = subprocess.run([str(KIT / "bin" / "mpy-cross"), "-march=" + march, "-s", path.name,
                                "-o", str(out.with_suffix(".mpy")), str(path)], capture_output=True, text=True)
            if r.returncode != 0:
                raise AssertionError("mpy-cross -march=%s %s:\n%s" % (march, rel, r.stderr))


_stages = {}


def stage(march):
    """A folder with only the repo's device/ and boards/ packages (as .py, or as
    .mpy for `march`): small enough for the 512 KiB ROMFS slot of the microbit."""
    if march not in _stages:
        d = _tmpdir("myohand-stage-")
        for pkg in ("device", "boards"):
            _copy_tree(ROOT / pkg, d / pkg, march)
        host = _tmpdir("myohand-host-")     # host.protocol: the link's desktop facade, which the codec tests import
        for name in ("__init__.py", "protocol.py"):
            shutil.copyfile(ROOT / "host" / name, host / name)
        _copy_tree(host, d / "host", march)
        _stages[march] = d
    return _stages[march]


def run_board(board, code, mpy=False, extra_path=(), timeout=300, check=True):
    """Run `code` on an emulated board; return (returncode, stdout, stderr)."""
    march = MARCH[board] if mpy else None
    tmp = _tmpdir("myohand-run-")
    script = tmp / "main_test.py"
    script.write_text(code)
    cmd = [sys.executable, str(KIT / "run.py"), "--board", board, "--quiet",
           "--timeout", str(timeout), "--mount", str(stage(march))]
    for i, p in enumerate(extra_path):
        d = tmp / ("x%d" % i)
        _copy_tree(p, d, march)
        cmd += ["--mount", str(d)]
    cmd.append(str(script))
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout + 60)
    shutil.rmtree(tmp, ignore_errors=True)
    _tmp.remove(str(tmp))
    return proc.returncode, proc.stdout.replace("\r\n", "\n"), proc.stderr.replace("\r\n", "\n")


def run_micropython(code, stdin=None, extra_path=(), timeout=300, check=True, target=None):
    """Run `code` (a string) under MicroPython with the repo root on sys.path;
    return its stdout. Raises AssertionError with stderr if it fails.
    `target` defaults to the current `mcu` test's target (else unix-x64)."""
    target = target or _current
    if target in UNIX:
        exe = micropython_exe() if target == "unix-x64" else str(KIT / "bin" / "micropython-unix-i386")
        proc = subprocess.run([exe, "-c", code], input=stdin, capture_output=True, text=True,
                              cwd=ROOT, env=mpy_env(extra_path), timeout=timeout)
        rc, out, err = proc.returncode, proc.stdout, proc.stderr
    else:
        if stdin is not None:
            raise ValueError("target %s has no stdin: restrict the test with mcu(targets=UNIX)" % target)
        board, mpy = board_of(target)
        rc, out, err = run_board(board, code, mpy, extra_path, timeout)
    if check and rc != 0:
        raise AssertionError("micropython (%s) failed (%d):\n%s\n%s" % (target, rc, out, err))
    return out
