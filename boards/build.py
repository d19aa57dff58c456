"""Desktop tool (CPython): what goes on each board, its mip package.json, and
precompiled .mpy builds.

    python -m boards.build package-json          # rewrite boards/<board>/package.json
    python -m boards.build mpy pico              # build/pico/: .mpy for armv6m + main.py
    python -m boards.build mpy pico --arch armv7emsp --out build/pico2

A board gets every `device/*.py` except the desktop-only ones (HOST_ONLY:
the host's protocol parsers and the HIL subprocess entry point),
`boards/__init__.py`, the shared board modules it imports (SHARED) and its
own `boards/<board>/*.py` under the mip target (default /lib); `main.py` is
copied separately to the board's root, where the firmware runs it at boot.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BOARDS = ("pico", "esp32", "circuitpython")
# -march per target (native/viper code is compiled for it; bytecode is portable)
ARCHS = {
    "pico": "armv6m",          # RP2040 (Cortex-M0+)
    "pico2": "armv7emsp",      # RP2350 Arm (Cortex-M33, single-precision FPU)
    "pico2-riscv": "rv32imc",  # RP2350 RISC-V (Hazard3)
    "esp32": "xtensawin",      # ESP32, ESP32-S2/S3
    "esp32c3": "rv32imc",      # ESP32-C3/C6 (RISC-V)
}
ALL_ARCHS = ("armv6m", "armv7m", "armv7emsp", "xtensawin", "rv32imc")
# boards/-level modules each board's HAL imports (machine_hal needs `machine`: not on CircuitPython)
SHARED = {
    "pico": ("hal_common.py", "machine_hal.py"),
    "esp32": ("hal_common.py", "machine_hal.py"),
    "circuitpython": ("hal_common.py",),
}


# device/ modules a board never imports (the board loop uses device.frames,
# device.payloads, device.board_loop, device.links and, on demand, device.hil)
HOST_ONLY = ("protocol.py", "link_main.py")


def files(board):
    """[(destination under the target, path relative to the repo)] for `board`."""
    if board not in BOARDS:
        raise ValueError("unknown board %r (have %s)" % (board, ", ".join(BOARDS)))
    out = [("boards/__init__.py", "boards/__init__.py")]
    for name in SHARED[board]:
        out.append(("boards/" + name, "boards/" + name))
    for p in sorted((ROOT / "boards" / board).glob("*.py")):
        if p.name not in ("main.py", "boot.py"):    # these go to the root
            out.append(("boards/%s/%s" % (board, p.name), "boards/%s/%s" % (board, p.name)))
    for p in sorted((ROOT / "device").glob("*.py")):
        if p.name not in HOST_ONLY:
            out.append(("device/" + p.name, "device/" + p.name))
    return out


def package_json(board):
    """mip package.json text (URLs relative to boards/<board>/)."""
    urls = [[dest, os.path.relpath(ROOT / src, ROOT / "boards" / board).replace(os.sep, "/")]
            for dest, src in files(board)]
    return json.dumps({"urls": urls, "deps": [], "version": "0.1.0"}, indent=1) + "\n"


def write_package_json():
    for b in BOARDS:
        (ROOT / "boards" / b / "package.json").write_text(package_json(b))


def mpy_cross_exe():
    exe = Path(sys.executable).parent / "mpy-cross"
    return str(exe) if exe.exists() else "mpy-cross"


def build_mpy(board, arch=None, out=None):
    """Compile the board's files to .mpy under `out` (default build/<board>)."""
    if board == "circuitpython":
        raise ValueError("CircuitPython reads only its own .mpy format: copy the .py files, "
                         "or use the mpy-cross release matching your CircuitPython version")
    arch = arch or ARCHS[board]
    out = Path(out) if out else ROOT / "build" / board
    for dest, src in files(board):
        target = out / (dest[:-3] + ".mpy")
        target.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run([mpy_cross_exe(), "-march=" + arch, "-o", str(target), "-s", dest, str(ROOT / src)],
                       check=True)
    (out / "main.py").write_text((ROOT / "boards" / board / "main.py").read_text())
    return out


def main(argv=None):
    import argparse
    ap = argparse.ArgumentParser(prog="python -m boards.build")
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("package-json", help="rewrite boards/<board>/package.json")
    m = sub.add_parser("mpy", help="precompile a board's files with mpy-cross")
    m.add_argument("board", choices=[b for b in BOARDS if b != "circuitpython"])
    m.add_argument("--arch", choices=ALL_ARCHS, help="-march (default: %s)" % ARCHS)
    m.add_argument("--out", help="output folder (default build/<board>)")
    a = ap.parse_args(argv)
    if a.cmd == "package-json":
        write_package_json()
    else:
        print(build_mpy(a.board, a.arch, a.out))


if __name__ == "__main__":
    main()
