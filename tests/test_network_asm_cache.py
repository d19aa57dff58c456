"""`network_asm.mlp` refills its address table only when the model changes:
calls that alternate between models (and a model built after the others)
give the pure-Python network's integers every time, heap locked."""

import pytest

from mpy import kernel_impls, run_micropython

SCRIPT = r"""
import micropython
from array import array
from device.dsp import network
from device.trained import weights, weights_fd
from device.model import load_model
try:
    from device.dsp import network_asm as A
except (ImportError, SyntaxError, AttributeError):
    A = None
print("asm", A is not None)
if A is not None:
    ms = [load_model(weights), load_model(weights_fd), load_model(weights)]
    feats = [array("i", bytes(4 * (m.n_in + 6))) for m in ms]
    o1 = array("i", bytes(4 * 11))
    o2 = array("i", bytes(4 * 11))
    seed = 9
    same = 0
    for rep in range(90):
        i = (rep * 7 + rep // 5) % 3            # an irregular order of the three models
        m, f = ms[i], feats[i]
        for j in range(m.n_in):
            seed = (seed * 1103 + 12345) & 0x7FFFF
            f[j] = (seed << (rep % 11)) & 0x3FFFFFFF
        c1 = network.mlp(m, f, o1)
        micropython.heap_lock()
        try:
            c2 = A.mlp(m, f, o2)
        finally:
            micropython.heap_unlock()
        same += c1 == c2 and o1[:m.n_out + 1] == o2[:m.n_out + 1]
    print("same", same)
"""


@pytest.mark.mcu
def test_asm_network_follows_model_changes(mcu):
    lines = run_micropython(SCRIPT).strip().splitlines()
    asm = "asm" in kernel_impls(mcu)
    assert lines[0] == "asm %s" % asm
    if asm:
        assert lines[1] == "same 90"
