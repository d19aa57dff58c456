"""Desktop tool (CPython): the complete file set for a board, with your weights.

    python -m boards.build BOARD [--weights W.py] [--out DIR]   # build/BOARD/: what goes on the board
    python -m boards.build package-json                         # rewrite boards/<hal>/package.json
    python -m boards.build mpy HAL [--arch A] [--out DIR]       # the older form: .mpy for one -march

BOARD is a profile of `boards.profiles` (pico, pico2, pico2-riscv, esp32,
esp32c3, feather-m4). A MicroPython board gets every file precompiled by
mpy-cross for its `-march` (the inline-Thumb `*_asm.py` twins only on ARM:
elsewhere they do not compile and `device.kernels` uses the viper twins);
a CircuitPython board gets the .py sources without the viper/asm twins
(CircuitPython has neither, and reads only its own .mpy format). The weights
(`--weights`, else the board's default for its sample rate,
`profiles[BOARD]["weights"]`) go in as `device/weights.py` after they are
checked against the board (rate, channels, ADC range): a module the board
could not run is refused with one line, exit status 2. The tool prints every
file that goes on the board, its size, and the total against the board's
flash (`flash_bytes`).

What a board gets (`files`): every `device/*.py` except the desktop-only ones
(HOST_ONLY: the host's protocol parsers and the HIL subprocess entry point)
and the other default weights modules, `boards/__init__.py`, the shared board
modules its HAL imports (SHARED) and its own `boards/<hal>/*.py`; `main.py`
(and on CircuitPython `boot.py`) go to the board's root.
"""

import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

try:
    from boards import profiles
except ImportError:                     # run as a script from boards/
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from boards import profiles

ROOT = Path(__file__).resolve().parent.parent
BOARDS = ("pico", "esp32", "circuitpython")       # HAL folders (one package.json each)
# -march per target of the older `mpy HAL --arch` form (native/viper code is compiled for it)
ARCHS = {name: p["arch"] for name, p in profiles.PROFILES.items() if p["arch"]}
ALL_ARCHS = ("armv6m", "armv7m", "armv7emsp", "xtensawin", "rv32imc")
# boards/-level modules each board's HAL imports (machine_hal needs `machine`: not on CircuitPython)
SHARED = {
    "pico": ("hal_common.py", "machine_hal.py"),
    "esp32": ("hal_common.py", "machine_hal.py"),
    "circuitpython": ("hal_common.py",),
}
HAL_FS_HZ = {"pico": 2000, "esp32": 1000, "circuitpython": 1000}    # boards/<hal>/pins.FS_HZ (tested)
HAL_ARCH = {"pico": "armv6m", "esp32": "xtensawin", "circuitpython": None}   # the mip tree's .py twins

# device/ modules a board never imports (the board loop uses device.frames,
# device.payloads, device.board_loop, device.links and, on demand, device.hil)
HOST_ONLY = ("protocol.py", "link_main.py")
WEIGHTS_DEST = "device/weights.py"
EXIT_USAGE = 2


class BuildError(Exception):
    """A build the user asked for that cannot be made (one line)."""


def _default_weights(fs_hz):
    for p in profiles.PROFILES.values():
        if p["fs_hz"] == fs_hz and p["runtime"] != "sim":
            return p["weights"]
    raise ValueError("no default weights for %d Hz" % fs_hz)


def _weights_fs(path):
    m = re.search(r"^FS = (\d+)$", (ROOT / path).read_text(), re.M)
    return int(m.group(1)) if m else None


def _twin_ok(name, arch, runtime):
    """Does the fast twin `name` (device/*_asm.py, *_viper.py) go into a build for `arch`?"""
    if runtime == "circuitpython":
        return not name.endswith(("_viper.py", "_asm.py"))
    if name.endswith("_asm.py"):
        return arch is None or arch in profiles.THUMB_ARCHS
    return True


def files(hal, arch=None, weights=None):
    """[(destination under the target, source path: relative to the repo or
    absolute)] for the HAL folder `hal`; `arch` None: the twins of the HAL's
    own family (its package.json); `weights`: the module installed as
    device/weights.py (default: the one trained at the HAL's rate)."""
    if hal not in BOARDS:
        raise ValueError("unknown board %r (have %s)" % (hal, ", ".join(BOARDS)))
    runtime = "circuitpython" if hal == "circuitpython" else "micropython"
    arch = arch if arch is not None else HAL_ARCH[hal]
    fs_hz = HAL_FS_HZ[hal]
    out = [("boards/__init__.py", "boards/__init__.py")]
    for name in SHARED[hal]:
        out.append(("boards/" + name, "boards/" + name))
    for p in sorted((ROOT / "boards" / hal).glob("*.py")):
        if p.name not in ("main.py", "boot.py"):    # these go to the root
            out.append(("boards/%s/%s" % (hal, p.name), "boards/%s/%s" % (hal, p.name)))
    defaults = {p["weights"] for p in profiles.PROFILES.values()}
    for p in sorted((ROOT / "device").glob("*.py")):
        rel = "device/" + p.name
        if p.name in HOST_ONLY or not _twin_ok(p.name, arch, runtime):
            continue
        if rel == WEIGHTS_DEST:
            out.append((WEIGHTS_DEST, os.fspath(weights) if weights else _default_weights(fs_hz)))
        elif rel in defaults:
            continue                                # another rate's default: not this board's
        elif p.name.startswith("weights") and _weights_fs(rel) not in (None, fs_hz):
            continue                                # an alternative module trained at another rate
        else:
            out.append((rel, rel))
    return out


def package_json(hal):
    """mip package.json text (URLs relative to boards/<hal>/)."""
    urls = [[dest, os.path.relpath(ROOT / src, ROOT / "boards" / hal).replace(os.sep, "/")]
            for dest, src in files(hal)]
    return json.dumps({"urls": urls, "deps": [], "version": "0.1.0"}, indent=1) + "\n"


def write_package_json():
    for b in BOARDS:
        (ROOT / "boards" / b / "package.json").write_text(package_json(b))


_EXE = []


def mpy_cross_exe():
    """The mpy-cross binary of the `mpy-cross` package (called directly: its
    console script starts a Python per file), else the one beside this
    Python or on PATH; BuildError naming the extra when there is none."""
    if _EXE:
        return _EXE[0]
    try:
        import mpy_cross
        binary = mpy_cross.mpy_cross
        if os.access(binary, os.X_OK):
            _EXE.append(binary)
            return binary
    except (ImportError, SystemExit, AttributeError):
        pass
    exe = Path(sys.executable).parent / "mpy-cross"
    if exe.exists():
        return str(exe)
    found = shutil.which("mpy-cross")
    if found:
        return found
    raise BuildError("install myohand[board] for python -m boards.build (mpy-cross is missing): "
                     "pip install -e '.[board]'")


def load_weights_file(path):
    """device.model.Model of the weights module at `path`; BuildError (one
    line naming the file) if it is missing or not a valid weights module."""
    from device import model as dmodel
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise BuildError("--weights %s: no such file" % path)
    spec = importlib.util.spec_from_file_location("weights", path)
    mod = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(mod)
    except Exception as e:
        raise BuildError("--weights %s is not a weights module: %s: %s"
                         % (path, type(e).__name__, str(e).split("\n")[0])) from None
    mod.__name__ = path
    try:
        return dmodel.load_model(mod)
    except dmodel.WeightsError as e:
        raise BuildError(str(e)) from None


def check_weights(board, path):
    """Model of the weights at `path` (repo-relative or absolute); BuildError
    if board `board` could not run them."""
    m = load_weights_file(path if os.path.isabs(path) else ROOT / path if not os.path.exists(path) else path)
    bad = profiles.problems(board, m.fs, m.channels, m.adc_min, m.adc_max)
    if bad:
        fits = profiles.fitting(m.fs, m.channels, m.adc_min, m.adc_max)
        raise BuildError("%s cannot run on %s: %s (it fits: %s; refit with trainer fit --board %s)"
                         % (path, board, "; ".join(bad), ", ".join(fits) or "no board", board))
    return m


def _mpy_compile(src, dest, target, arch):
    r = subprocess.run([mpy_cross_exe(), "-march=" + arch, "-o", str(target), "-s", dest, str(src)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        raise BuildError("mpy-cross -march=%s %s: %s" % (arch, dest, (r.stderr.strip().splitlines() or ["failed"])[-1]))


def build(board, weights=None, out=None):
    """Write board `board`'s complete file set under `out` (default
    build/<board>); returns [(path on the board, bytes)] and the profile."""
    try:
        p = profiles.get(board)
    except ValueError as e:
        raise BuildError(str(e)) from None
    if p["hal"] is None:
        raise BuildError("%s needs no build: python -m hal_sim --weights W.py runs the weights there" % board)
    weights = os.fspath(weights) if weights else p["weights"]
    check_weights(board, weights)
    src_w = os.path.abspath(weights) if os.path.exists(weights) else os.fspath(ROOT / weights)
    out = Path(out) if out else ROOT / "build" / board
    if out.exists():
        shutil.rmtree(out)      # a build is the whole set: nothing of an older one stays
    out.mkdir(parents=True)
    placed = []
    for dest, src in files(p["hal"], arch=p["arch"] or "", weights=src_w):
        s = Path(src) if os.path.isabs(src) else ROOT / src
        if p["arch"]:
            rel = dest[:-3] + ".mpy"
            target = out / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            _mpy_compile(s, dest, target, p["arch"])
        else:
            rel = dest
            target = out / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(s, target)
        placed.append((rel, target.stat().st_size))
    roots = [("main.py", "main.py")] if p["runtime"] == "micropython" else \
        [("main.py", "code.py"), ("boot.py", "boot.py")]
    for src_name, dest in roots:
        target = out / dest
        shutil.copyfile(ROOT / "boards" / p["hal"] / src_name, target)
        placed.append((dest, target.stat().st_size))
    return out, placed, p


def build_mpy(board, arch=None, out=None):
    """The older form: compile HAL folder `board`'s files (with its default
    weights) to .mpy for `arch` under `out` (default build/<board>)."""
    if board == "circuitpython":
        raise BuildError("CircuitPython reads only its own .mpy format: python -m boards.build feather-m4 "
                         "copies the .py files")
    arch = arch or HAL_ARCH[board]
    out = Path(out) if out else ROOT / "build" / board
    for dest, src in files(board, arch=arch):
        target = out / (dest[:-3] + ".mpy")
        target.parent.mkdir(parents=True, exist_ok=True)
        _mpy_compile(ROOT / src, dest, target, arch)
    (out / "main.py").write_text((ROOT / "boards" / board / "main.py").read_text())
    return out


def copy_command(board, out):
    """The command that puts the build at `out` on a real board."""
    p = profiles.get(board)
    if p["runtime"] == "circuitpython":
        return "cp -r %s/* /media/$USER/CIRCUITPY/" % out
    return "cd %s && mpremote cp -r device boards : + cp main.py :main.py + reset" % out


def report(board, out, placed, p):
    """Lines: every file that goes on the board with its size, the total against the flash."""
    lines = ["%s (%s): %d files for the board's filesystem root, from %s" % (board, p["title"], len(placed), out)]
    w = max(len(r) for r, _ in placed)
    for rel, n in placed:
        lines.append("  %-*s %7d bytes" % (w, rel, n))
    total = sum(n for _, n in placed)
    lines.append("total %d bytes = %.1f %% of the board's %d-byte filesystem (%s, %s kernels)"
                 % (total, 100.0 * total / p["flash_bytes"], p["flash_bytes"],
                    ("mpy-cross -march=%s" % p["arch"]) if p["arch"] else ".py sources",
                    "+".join(p["kernels"] + ("python",))))
    if total > p["flash_bytes"]:
        lines.append("warning: the build is larger than the board's filesystem")
    rel = os.path.relpath(out)
    lines.append("copy it: " + copy_command(board, str(out) if rel.startswith("..") else rel))
    return lines


def main(argv=None):
    import argparse
    argv = sys.argv[1:] if argv is None else list(argv)
    prog = "python -m boards.build"

    class Parser(argparse.ArgumentParser):
        def error(self, message):
            raise BuildError("%s (see %s --help)" % (message, self.prog))

    try:
        if argv and argv[0] in ("package-json", "mpy"):
            ap = Parser(prog=prog)
            sub = ap.add_subparsers(dest="cmd", required=True)
            sub.add_parser("package-json", help="rewrite boards/<hal>/package.json")
            m = sub.add_parser("mpy", help="precompile a HAL folder's files with mpy-cross")
            m.add_argument("board", choices=[b for b in BOARDS if b != "circuitpython"])
            m.add_argument("--arch", choices=ALL_ARCHS, help="-march (default: %s)" % HAL_ARCH)
            m.add_argument("--out", help="output folder (default build/<board>)")
            a = ap.parse_args(argv)
            if a.cmd == "package-json":
                write_package_json()
            else:
                print(build_mpy(a.board, a.arch, a.out))
            return 0
        ap = Parser(prog=prog, description="Build the complete file set for a board: "
                    + ", ".join("%s (%s)" % (b, profiles.PROFILES[b]["title"]) for b in profiles.HARDWARE)
                    + ". Other forms: %s package-json | mpy HAL [--arch A] [--out DIR]." % prog)
        ap.add_argument("board", metavar="BOARD", choices=profiles.HARDWARE,
                        help="one of %s" % ", ".join(profiles.HARDWARE))
        ap.add_argument("--weights", metavar="W.py",
                        help="weights module from trainer fit (default: the board's default for its rate)")
        ap.add_argument("--out", metavar="DIR", help="output folder (default build/BOARD; replaced)")
        a = ap.parse_args(argv)
        out, placed, p = build(a.board, a.weights, a.out)
        print("\n".join(report(a.board, out, placed, p)))
        return 0
    except BuildError as e:
        print("%s: error: %s" % (prog, e), file=sys.stderr)
        return EXIT_USAGE
    except OSError as e:
        print("%s: error: %s" % (prog, e), file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
