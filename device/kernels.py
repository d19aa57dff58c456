"""Picks the fastest available implementation of the hot kernels at import.

`IMPLS` maps an implementation name to its kernels (None: not imported yet,
`get` imports it); `DEFAULT` is the name used by `device.pipeline`. Viper exists only on MicroPython ports with the
native emitter: on CPython importing the viper modules raises ImportError,
on CircuitPython (no viper) a SyntaxError; both leave the pure-Python twins.
On ARM ports with inline Thumb assembly, "asm" is the viper set with td3, fd8 and
the network replaced by their `asm_thumb` twins (`features_td_asm`,
`features_fd_asm`, `network_asm`); anywhere else importing those modules raises ImportError, SyntaxError or AttributeError and "asm" is absent.
"""

from device import features_fd, features_td, network

_NET_BOUND = {}     # impl -> (core, table): networks that bind their arrays once

IMPLS = {
    "python": {"td3": features_td.td3, "hudgins4": features_td.hudgins4,
               "fd8": features_fd.fd8, "mlp": network.mlp},
}
DEFAULT = "python"

try:
    from device import features_fd_viper, features_td_viper, network_viper
except (ImportError, SyntaxError):
    pass
else:
    IMPLS["viper"] = {"td3": features_td_viper.td3, "hudgins4": features_td_viper.hudgins4,
                      "fd8": features_fd_viper.fd8, "mlp": network_viper.mlp}
    DEFAULT = "viper"

try:
    from device import features_td_asm, network_asm
except (ImportError, SyntaxError, AttributeError):     # AttributeError: a `micropython` without asm_thumb
    pass
else:
    # fd8 (device/features_fd_asm.py) is imported by `get` on first use: compiled
    # from .py it needs ~50 KB of heap for a moment, which a td3 board never spends
    IMPLS["asm"] = dict(IMPLS[DEFAULT], td3=features_td_asm.td3, fd8=None, mlp=network_asm.mlp)
    DEFAULT = "asm"
    _NET_BOUND = {"asm": (network_asm.core, network_asm.table)}


def get(impl, name):
    """Kernel `name` ("td3", "hudgins4", "fd8", "mlp") of implementation `impl`
    (importing a lazily loaded one now; call it when building, not per window)."""
    k = IMPLS[impl]
    f = k[name]
    if f is None:
        from device import features_fd_asm
        f = k[name] = features_fd_asm.fd8
    return f


def bind_mlp(impl, model, feats, out):
    """(core, table) with `core(table)` == `IMPLS[impl]["mlp"](model, feats,
    out)` for an implementation whose network binds its arrays once (asm; the
    caller keeps model, feats and out alive), else (None, None)."""
    b = _NET_BOUND.get(impl)
    if b is None:
        return None, None
    return b[0], b[1](model, feats, out)
