"""The App from .py on the emulated 32-bit boards (143 KB heap): a board that
compiles device/ on boot (after `mpremote cp`) builds the App, the link
board and runs windows with room to spare. The probe is mcu_bench's
(`benchmarks/mcu_bench.py` HEAP: what boards/pico/main.py imports, then
`board_main.build` with a do-nothing HAL and a link with no host)."""

import sys

import pytest

import mpy
from mpy import ROOT, run_micropython

sys.path.insert(0, str(ROOT / "benchmarks"))
import mcu_bench  # noqa: E402

MARGIN_BYTES = 20 * 1024        # free after the App is built and has run windows


@pytest.mark.mcu(targets=("microbit-py", "mps2-an385-py"))
@pytest.mark.parametrize("pad", mcu_bench.HEAP_LAYOUTS)
def test_app_from_py_builds_and_runs_with_a_heap_margin(pad):
    h = mcu_bench.parse_heap(run_micropython(mcu_bench.heap_probe(pad, windows=6)))
    assert h["app_running_bytes"] is not None, "MemoryError while building the App from .py: %r" % h
    assert h["free_bytes"] >= MARGIN_BYTES, h


@pytest.mark.mcu(targets=mpy.UNIX)
def test_load_weights_forgets_the_validator_and_the_weights_on_micropython():
    out = run_micropython("""
import sys
from device import board_main
m = board_main.load_weights()
import device
print(sorted(n for n in ["device.trained.weights"] + ["device." + v for v in board_main.VALIDATOR]
             if n in sys.modules), hasattr(device, "model"), hasattr(device.trained, "weights"))
from device import model
from device.trained import weights      # importing again compiles them again
print(model.load_model(weights).checksum == m.checksum)
""")
    assert out.split("\n")[:2] == ["[] False False", "True"], out


@pytest.mark.mcu(targets=mpy.UNIX)
def test_boot_packing_gives_the_gc_threshold_back():
    out = run_micropython("""
import gc
gc.threshold(16384)      # a multiple of the GC block on every port
from device import board_main
print(gc.threshold())
board_main.packed(True)
print(gc.threshold())
board_main.packed(False)
print(gc.threshold())
""")
    assert out.split() == ["16384", "2048", "16384"], out


def test_forget_leaves_cpython_modules_alone():
    from device import board_main, model
    board_main.forget("device.model")
    assert sys.modules["device.model"] is model
