"""Run code inside the real MicroPython unix interpreter (a subprocess)."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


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


def run_micropython(code, stdin=None, extra_path=(), timeout=120, check=True):
    """Run `code` (a string) under micropython with the repo root on sys.path;
    return its stdout. Raises AssertionError with stderr if it fails."""
    proc = subprocess.run([micropython_exe(), "-c", code], input=stdin, capture_output=True,
                          text=True, cwd=ROOT, env=mpy_env(extra_path), timeout=timeout)
    if check and proc.returncode != 0:
        raise AssertionError("micropython failed (%d):\n%s\n%s" % (proc.returncode, proc.stdout, proc.stderr))
    return proc.stdout
