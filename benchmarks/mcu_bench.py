"""Instruction counts of the device code on emulated 32-bit Cortex-M boards.

    python benchmarks/mcu_bench.py [--json] [--kit DIR] [--target armv6m|armv7m] [--heap-pads N,N,..]

Runs `benchmarks/device_bench.py` and a heap probe under qemu-system-arm on the mcu-emu
kit's boards (`../shared/tools/mcu-emu` from the repo root): microbit =
Cortex-M0, armv6m (the RP2040's instruction set) and mps2-an385 = Cortex-M3,
armv7m. The kit's qemu clock advances 1 ns per executed instruction, so a
`ticks_us` difference of 1 us is 1000 instructions: deterministic and
independent of the host's load. Prints, per target: k instructions per window
for each pipeline x kernel, for one whole `App.step()` (classify + smooth +
control + drivers; also alone in a fresh interpreter over 8 qstr layouts,
with the heap unlocked and locked) and for one link frame encode/decode; heap bytes in use
(`gc.mem_alloc()` after `gc.collect()`) after importing the device package and
with the App built and running, free, the largest free block and the qstrs
interned, as a board boots (`HEAP`: what boards/pico/main.py imports and
`board_main.build`, a do-nothing HAL, a link with no host, 4 windows;
MemoryError: the build found no block), in 4 heap layouts (the first one's
figures, the least free over all and how many failed), with device/ as .py
(compiled into RAM, as after `mpremote cp`) and as .mpy in ROM (frozen-like);
and an estimate of RP2040 milliseconds at 125 MHz assuming CPI cycles per
instruction.
With --json the last line is one object:
{"targets": {"armv6m": {"td3": {"viper": {"kinstr_per_window", "alloc_bytes"},
 "python": {...}, "asm": {...}}, "fd8": {...}, "app_step_kinstr", "app_step_layouts_kinstr",
 "app_step_layouts_locked_kinstr", "quality_kinstr": {impl: k instr},
 "plausible_kinstr": {impl: k instr} (the plausibility check, device.safety.plausible, per window;
 the asm family runs the viper scan), "heap_py": {"app_running_bytes", "free_bytes",
 "max_free_block_bytes", "qstrs", "layouts": {"min_free_bytes", "memory_errors"}, ...},
 "heap_mpy": {...}, "heap_used_bytes", ...}, "armv7m": {...}}}
(--target: only that target's object).
"""

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_KIT = ROOT.parent / "shared" / "tools" / "mcu-emu"
TARGETS = {"armv6m": "microbit", "armv7m": "mps2-an385"}
RP2040_MHZ = 125
CPI = 1.3           # assumed cycles per instruction on a Cortex-M0+ running MicroPython (kit README: 1.1-1.5)
PAPER_MS = {"td3": 26, "fd8": 198}     # the paper's Arduino Mega per-window times (TD, FD)

# Heap probe: fresh interpreter, what a board's main.py does (boards/pico/main.py
# without its machine-bound HAL): import device.board_main and device.link.links,
# then board_main.build (the weights, the App, the link Board in MODE_RUN) with
# a do-nothing HAL (bench_hal.BenchHAL) and a link with no host, run WINDOWS windows. PAD dummy
# qstrs and PAD short-lived bytearrays first shift the heap's layout (a
# different main.py or HAL). A MemoryError while building is a boot failure
# (board_main.build catches it): printed as -1.
HEAP = r"""
import gc, sys, micropython
for i in range(%d):
    getattr(sys, "pad%%d" %% i, None)
junk = [bytearray(16 * (i %% 5 + 1)) for i in range(%d)]
del junk
gc.collect()
m0 = gc.mem_alloc()
from device import board_main
from device.link.links import UartLink
gc.collect()
m1 = gc.mem_alloc()
from bench_hal import BenchHAL


class NoHost:
    def any(self):
        return 0

    def readinto(self, buf, n=-1):
        return 0

    def write(self, buf, n=-1):
        return n


board = board_main.build(BenchHAL(), lambda: UartLink(NoHost()))
if board.app is None:
    if "memory allocation failed" not in board.boot_error:
        raise SystemExit(board.boot_error)
    board = None
    gc.collect()
    m2 = -1
else:
    board.run(max_windows=%d)
    if board.app.windows < %d or board.app.hold:
        raise SystemExit("the App did not run: %%r" %% board.app.last_error)
    gc.collect()
    m2 = gc.mem_alloc()
print("HEAP", m0, m1, m2, gc.mem_free())
micropython.mem_info()
micropython.qstr_info()
"""
HEAP_WINDOWS = 4
HEAP_LAYOUTS = (0, 10, 20, 30)     # PAD of each heap-probe layout (--heap-pads)
BLOCK_BYTES = 16                    # GC block on a 32-bit port (mem_info counts blocks)


def heap_probe(pad=0, windows=HEAP_WINDOWS):
    """The heap probe's script for layout `pad`, with `bench_hal.py`'s text in
    place of its import (a board compiles its HAL from .py into RAM; the
    probe's mount holds device/ and boards/ only)."""
    hal = (ROOT / "benchmarks" / "bench_hal.py").read_text()
    return (HEAP % (pad, pad, windows, windows)).replace("from bench_hal import BenchHAL\n", hal, 1)


def parse_heap(out):
    """{base_bytes, after_import_bytes, app_running_bytes (None: MemoryError),
    free_bytes, max_free_block_bytes, qstrs} from the heap probe's output."""
    line = [x for x in out.splitlines() if x.startswith("HEAP")][0]
    m0, m1, m2, free = map(int, line.split()[1:])
    block = int(re.search(r"max free sz: (\d+)", out).group(1)) * BLOCK_BYTES
    qstrs = int(re.search(r"n_qstr=(\d+)", out).group(1))
    return {"base_bytes": m0, "after_import_bytes": m1, "app_running_bytes": None if m2 < 0 else m2,
            "free_bytes": free, "max_free_block_bytes": block, "qstrs": qstrs}


# App step alone in a fresh interpreter (what a board's loop runs), after PAD
# dummy qstrs: MicroPython's attribute lookup cache is keyed by map address and
# qstr number, so one layout can be lucky or unlucky by tens of percent; the
# bench samples LAYOUTS of them and reports mean, min and max.
APP = r"""
import sys, micropython
for i in range(%d):
    getattr(sys, "pad%%d" %% i, None)       # a new qstr each
from time import ticks_us, ticks_diff
import device.app, device_bench as B
hal = B.BenchHAL()
app = device.app.App(hal)
app.start(app.cfg.SAFE_POSTURE_DD)   # as from a record: the servos live
hal.feed(app.model.window - app.model.hop)
tot = [0, 0]
for i in range(40):
    hal.feed(app.model.hop)
    lock = i & 1
    if lock:
        micropython.heap_lock()
    t0 = ticks_us()
    ok = app.step()
    d = ticks_diff(ticks_us(), t0)
    if lock:
        micropython.heap_unlock()
    if not ok:
        raise RuntimeError("no window processed")
    tot[lock] += d
print("STEP", tot[0] / 20, tot[1] / 20, app.hold)
"""
# Every other step runs with the heap locked: MicroPython's VM then puts the
# frame of a function with more than 11 words of locals and stack on the C
# stack (alloca) instead of allocating it from the GC heap and freeing it at
# return (py/objfun.c, VM_MAX_STATE_ON_STACK), as it does otherwise: the
# locked figure is the step without those heap round trips.
LAYOUTS = 8
PAD_STEP = 7        # dummy qstrs between layouts


def app_step_layouts(kit, board, stage, tmp):
    """Mean k instructions of one App.step() per qstr layout (device/ as .mpy):
    ([heap unlocked per layout], [heap locked per layout])."""
    out = []
    locked = []
    for k in range(LAYOUTS):
        script = Path(tmp) / ("app_step_%d.py" % k)
        script.write_text(APP % (k * PAD_STEP))
        line = [x for x in run(kit, board, script, stage, mpy=True).splitlines() if x.startswith("STEP")][0]
        step, step_locked, hold = line.split()[1:]
        if hold != "False":
            fail("app step bench: the App went on hold on %s" % board)
        out.append(round(float(step), 2))
        locked.append(round(float(step_locked), 2))
    return out, locked


def fail(msg):
    print("mcu_bench.py: " + msg, file=sys.stderr)
    sys.exit(2)


def kit_or_fail(kit, fail=fail):
    """The resolved mcu-emu kit folder; `fail(one line)` if it or qemu is missing."""
    kit = kit.resolve()
    if not (kit / "run.py").is_file():
        fail("no mcu-emu kit at %s (--kit DIR)" % kit)
    if shutil.which(os.environ.get("QEMU", "qemu-system-arm")) is None:
        fail("qemu-system-arm not found (apt-get install qemu-system-arm)")
    return kit


def stage_device(tmp):
    """A copy of device/ in `tmp`/stage (the folder a board mounts); its path."""
    stage = Path(tmp) / "stage"
    shutil.copytree(ROOT / "device", stage / "device", ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("device_bench.py", "bench_hal.py"):      # on the board's path
        shutil.copy(ROOT / "benchmarks" / name, stage / name)
    return stage


def run(kit, board, script, mount, mpy=False, timeout=900):
    cmd = [sys.executable, str(kit / "run.py"), "--board", board, "--quiet", "--timeout", str(timeout),
           "--mount", str(mount)] + (["--mpy"] if mpy else []) + [str(script)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout + 60)
    if p.returncode != 0:
        fail("%s on %s failed (%d):\n%s%s" % (Path(script).name, board, p.returncode, p.stdout, p.stderr))
    return p.stdout.replace("\r\n", "\n")


def measure(kit, arch, board, stage, tmp, pads=HEAP_LAYOUTS):
    # device/ as .mpy in ROM (as frozen code): bytecode and viper code are the same as
    # compiled on the board, and the 143 KB heap stays free for the bench's buffers
    out = run(kit, board, ROOT / "benchmarks" / "device_bench.py", stage, mpy=True)
    b = json.loads(out.strip().splitlines()[-1])
    res = {}
    for name, pipe in b["pipelines"].items():
        res[name] = {impl: {"kinstr_per_window": r["window_us"], "features_kinstr": r["features_us"],
                            "network_kinstr": r["network_us"], "alloc_bytes": r["alloc_bytes"]}
                     for impl, r in pipe["impls"].items()}
    res["app_step_kinstr"] = b["app"]["step_us"]
    res["quality_kinstr"] = {impl: r["quality_us"] for impl, r in b["quality"].items()}
    res["plausible_kinstr"] = {impl: r["plausible_us"] for impl, r in b.get("plausible", {}).items()}
    res["plausible_alloc_bytes"] = {impl: r["alloc_bytes"] for impl, r in b.get("plausible", {}).items()}
    lay, lay_locked = app_step_layouts(kit, board, stage, tmp)
    res["app_step_layouts_kinstr"] = {"mean": round(sum(lay) / len(lay), 2), "min": min(lay), "max": max(lay),
                                      "each": lay}
    res["app_step_layouts_locked_kinstr"] = {"mean": round(sum(lay_locked) / len(lay_locked), 2),
                                             "min": min(lay_locked), "max": max(lay_locked), "each": lay_locked}
    res["app_step_python_kinstr"] = b["app"]["step_python_us"]
    res["link_kinstr"] = {k[:-3]: v for k, v in b["link"].items()}
    for kind, mpy in (("py", False), ("mpy", True)):
        each = []
        for pad in pads:
            script = Path(tmp) / ("heap_probe_%d.py" % pad)
            script.write_text(heap_probe(pad))
            each.append(parse_heap(run(kit, board, script, stage, mpy)))
        res["heap_%s" % kind] = dict(each[0])
        res["heap_%s" % kind]["layouts"] = {
            "pads": list(pads), "free_bytes": [e["free_bytes"] if e["app_running_bytes"] is not None else None
                                                for e in each],
            "memory_errors": sum(1 for e in each if e["app_running_bytes"] is None),
            "min_free_bytes": min(e["free_bytes"] for e in each if e["app_running_bytes"] is not None)
            if any(e["app_running_bytes"] is not None for e in each) else None}
    res["heap_used_bytes"] = res["heap_py"]["app_running_bytes"]
    res["heap_used_bytes_mpy"] = res["heap_mpy"]["app_running_bytes"]
    res["rp2040_ms_estimate"] = {
        "mhz": RP2040_MHZ, "cycles_per_instruction": CPI,
        "td3_asm": round(res["td3"]["asm"]["kinstr_per_window"] * CPI / RP2040_MHZ, 3),
        "td3_viper": round(res["td3"]["viper"]["kinstr_per_window"] * CPI / RP2040_MHZ, 3),
        "td3_python": round(res["td3"]["python"]["kinstr_per_window"] * CPI / RP2040_MHZ, 3),
        "fd8_asm": round(res["fd8"]["asm"]["kinstr_per_window"] * CPI / RP2040_MHZ, 3),
        "fd8_viper": round(res["fd8"]["viper"]["kinstr_per_window"] * CPI / RP2040_MHZ, 3),
        "fd8_python": round(res["fd8"]["python"]["kinstr_per_window"] * CPI / RP2040_MHZ, 3),
        "app_step": round(res["app_step_kinstr"] * CPI / RP2040_MHZ, 3),
    }
    return res


def report(targets):
    print("k instructions per window (3 ch x 128 samples); 1 k instr = 1 us of the emulator's clock")
    cols = " ".join(["%12s"] * len(targets))
    print(("%-28s " + cols) % ("", *targets))
    rows = []
    for pipe in ("td3", "fd8"):
        for impl in [i for i in ("asm", "viper", "python") if i in next(iter(targets.values()))[pipe]]:
            rows.append(("%s %s window" % (pipe, impl), [t[pipe][impl]["kinstr_per_window"] for t in targets.values()]))
            rows.append(("  features", [t[pipe][impl]["features_kinstr"] for t in targets.values()]))
            rows.append(("  network", [t[pipe][impl]["network_kinstr"] for t in targets.values()]))
            rows.append(("  alloc bytes", [t[pipe][impl]["alloc_bytes"] for t in targets.values()]))
    for impl in ("viper", "python"):
        rows.append(("quality check %s" % impl, [t["quality_kinstr"].get(impl) for t in targets.values()]))
        rows.append(("plausibility check %s" % impl, [t["plausible_kinstr"].get(impl) for t in targets.values()]))
        rows.append(("  alloc bytes", [t["plausible_alloc_bytes"].get(impl) for t in targets.values()]))
    rows.append(("app step (default: asm)", [t["app_step_kinstr"] for t in targets.values()]))
    rows.append(("  alone, %d layouts: mean" % LAYOUTS, [t["app_step_layouts_kinstr"]["mean"] for t in targets.values()]))
    rows.append(("  alone: min - max", ["%.0f-%.0f" % (t["app_step_layouts_kinstr"]["min"], t["app_step_layouts_kinstr"]["max"])
                                        for t in targets.values()]))
    rows.append(("  heap locked: mean", [t["app_step_layouts_locked_kinstr"]["mean"] for t in targets.values()]))
    rows.append(("  heap locked: min - max", ["%.0f-%.0f" % (t["app_step_layouts_locked_kinstr"]["min"],
                                                             t["app_step_layouts_locked_kinstr"]["max"])
                                              for t in targets.values()]))
    rows.append(("app step (python)", [t["app_step_python_kinstr"] for t in targets.values()]))
    for k in ("state_encode", "state_decode", "samples_encode", "samples_decode"):
        rows.append(("link %s" % k.replace("_", " "), [t["link_kinstr"][k] for t in targets.values()]))
    for kind in ("py", "mpy"):
        for k in ("base_bytes", "after_import_bytes", "app_running_bytes", "free_bytes", "max_free_block_bytes",
                  "qstrs"):
            rows.append(("heap (.%s) %s" % (kind, k.replace("_bytes", "").replace("_", " ")),
                         ["MemoryError" if t["heap_" + kind][k] is None else t["heap_" + kind][k]
                          for t in targets.values()]))
        rows.append(("  %d layouts: min free" % len(next(iter(targets.values()))["heap_py"]["layouts"]["pads"]),
                     [t["heap_" + kind]["layouts"]["min_free_bytes"] for t in targets.values()]))
        rows.append(("  layouts with MemoryError", [t["heap_" + kind]["layouts"]["memory_errors"]
                                                    for t in targets.values()]))
    for name, vals in rows:
        print(("%-28s " + cols) % (name, *vals))
    if "armv6m" not in targets:
        return
    e = targets["armv6m"]["rp2040_ms_estimate"]
    print("ESTIMATE, not a measurement: RP2040 at %d MHz, assuming %.1f cycles per instruction (armv6m counts)"
          % (e["mhz"], e["cycles_per_instruction"]))
    print("  td3 window: asm %.2f ms, viper %.2f ms, python %.2f ms (paper, Arduino Mega: %d ms)"
          % (e["td3_asm"], e["td3_viper"], e["td3_python"], PAPER_MS["td3"]))
    print("  fd8 window: asm %.2f ms, viper %.2f ms, python %.2f ms (paper, Arduino Mega: %d ms)"
          % (e["fd8_asm"], e["fd8_viper"], e["fd8_python"], PAPER_MS["fd8"]))
    print("  app step (default kernels): %.2f ms of the 32 ms hop" % e["app_step"])


def main(argv=None):
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from host.checks import Parser, UsageError
    ap = Parser(prog="python benchmarks/mcu_bench.py", description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="last line: one JSON object")
    ap.add_argument("--target", choices=sorted(TARGETS), action="append",
                    help="only this target (repeatable; default: both)")
    ap.add_argument("--kit", type=Path, default=Path(os.environ.get("MCU_EMU_DIR") or DEFAULT_KIT),
                    help="mcu-emu kit folder (default ../shared/tools/mcu-emu from the repo root)")
    ap.add_argument("--heap-pads", default=",".join(map(str, HEAP_LAYOUTS)),
                    help="heap-probe layouts: dummy qstrs (and bytearrays) before the boot, comma-separated "
                         "(default %(default)s)")
    try:
        a = ap.parse_args(argv)
    except UsageError as e:             # a command-line mistake: one line, exit 2
        fail(str(e))
    try:
        pads = tuple(int(x) for x in a.heap_pads.split(","))
    except ValueError:
        fail("--heap-pads: comma-separated integers >= 0, got %r" % a.heap_pads)
    if min(pads) < 0:
        fail("--heap-pads: comma-separated integers >= 0, got %r" % a.heap_pads)
    kit = kit_or_fail(a.kit)
    with tempfile.TemporaryDirectory(prefix="mcu-bench-") as tmp:
        stage = stage_device(tmp)
        targets = {arch: measure(kit, arch, board, stage, tmp, pads) for arch, board in TARGETS.items()
                   if a.target is None or arch in a.target}
    report(targets)
    if a.json:
        print(json.dumps({"targets": targets}))


if __name__ == "__main__":
    main()
