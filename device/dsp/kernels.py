"""Picks the fastest available implementation of the hot kernels at import.

`IMPLS` maps an implementation name to its kernels, name -> function, each
imported by `get` on first use (None until then: a board compiling device/
from .py spends RAM only on the kernels its model uses); `DEFAULT` is the
name used by `device.dsp.pipeline`. Viper exists only on MicroPython ports with
the native emitter: on CPython importing a viper module raises ImportError,
on CircuitPython (no viper) a SyntaxError; both leave the pure-Python twins.
The probe is `device.dsp.pipeline_viper` (`Classifier.step`'s twin, which such a
port imports anyway). The default set's td3 and network (asm) are imported
at once. On ARM ports with inline Thumb assembly, "asm" is the
viper set with td3, fd8 and the network replaced by their `asm_thumb` twins
(`features_td_asm`, `features_fd_asm`, `network_asm`); anywhere else
importing those modules raises ImportError, SyntaxError or AttributeError
and "asm" is absent (the probe is `features_td_asm`).
"""

import device.dsp

# impl -> kernel name -> module of device/dsp/ that defines it (under that name)
_SOURCES = {
    "python": {"td3": "features_td", "hudgins4": "features_td", "fd8": "features_fd", "mlp": "network"},
    "viper": {"td3": "features_td_viper", "hudgins4": "features_td_viper", "fd8": "features_fd_viper",
              "mlp": "network_viper"},
    "asm": {"td3": "features_td_asm", "hudgins4": "features_td_viper", "fd8": "features_fd_asm",
            "mlp": "network_asm"},
}
IMPLS = {"python": dict.fromkeys(_SOURCES["python"])}
DEFAULT = "python"

try:
    from device.dsp import pipeline_viper  # noqa: F401  (the viper probe)
except (ImportError, SyntaxError):
    pass
else:
    IMPLS["viper"] = dict.fromkeys(_SOURCES["viper"])
    DEFAULT = "viper"

try:
    from device.dsp import features_td_asm  # noqa: F401  (the asm probe)
except (ImportError, SyntaxError, AttributeError):     # AttributeError: a `micropython` without asm_thumb
    pass
else:
    # the default td3 pipeline's kernels now, while the heap is young: compiled
    # from .py later, network_asm may find no contiguous block on a 143 KB heap
    from device.dsp import network_asm
    IMPLS["asm"] = dict.fromkeys(_SOURCES["asm"])
    IMPLS["asm"]["td3"] = features_td_asm.td3
    IMPLS["asm"]["mlp"] = network_asm.mlp
    DEFAULT = "asm"

_NET_BOUND = {"asm": ("core", "table")}     # networks that bind their arrays once (in the mlp module)


def _module(name):
    __import__("device.dsp." + name)
    return getattr(device.dsp, name)


def get(impl, name):
    """Kernel `name` ("td3", "hudgins4", "fd8", "mlp") of implementation `impl`
    (importing its module now on first use: call it when building, not per
    window)."""
    k = IMPLS[impl]
    f = k[name]
    if f is None:
        f = k[name] = getattr(_module(_SOURCES[impl][name]), name)
    return f


def bind_mlp(impl, model, feats, out):
    """(core, table) with `core(table)` == `get(impl, "mlp")(model, feats,
    out)` for an implementation whose network binds its arrays once (asm; the
    caller keeps model, feats and out alive), else (None, None)."""
    b = _NET_BOUND.get(impl)
    if b is None:
        return None, None
    m = _module(_SOURCES[impl]["mlp"])
    return getattr(m, b[0]), getattr(m, b[1])(model, feats, out)
