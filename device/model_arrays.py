"""`Model`: a validated weights module as the arrays the kernels read.

Built by `device.model.load_model` (which checks the module first); only this
small class stays loaded once a board has started: `device.model`, the
validator, is boot-only code (`device.board_main` drops it after loading, so
its bytecode compiled from .py does not hold heap the application needs).
"""

from array import array

from device import config


class Model:
    """A validated weights module, in the arrays the kernels read."""

    def __init__(self, f, where):
        self.source = where
        self.channels = f["CHANNELS"]
        self.fs = f["FS"]
        self.window = f["WINDOW"]
        self.hop = f["HOP"]
        self.adc_min = f["ADC_MIN"]
        self.adc_max = f["ADC_MAX"]
        self.electrodes = f["ELECTRODES"]
        self.features = f["FEATURES"]
        self.features_version = f["FEATURES_VERSION"]
        self.feature_params = f["FEATURE_PARAMS"]
        self.transform = f["TRANSFORM"]
        self.class_names = f["CLASS_NAMES"]
        self.n_in = f["N_IN"]
        self.n_hidden = f["N_HIDDEN"]
        self.n_out = f["N_OUT"]
        self.checksum = f["CHECKSUM"]
        self.dims = array("i", (self.n_in, self.n_hidden, self.n_out,
                                1 if self.transform == "log2" else 0, f["F1"], f["F2"]))
        w16 = array("h")
        for name in ("PRE", "OFF", "MUL", "W1", "W2"):
            for v in f[name]:
                w16.append(v)
        self.w16 = w16
        b32 = array("i")
        for name in ("B1", "B2"):
            for v in f[name]:
                b32.append(v + config.BIAS_OFFSET)
        self.b32 = b32
        self.z16 = array("h", bytes(2 * (self.n_in + self.n_hidden)))
        self.vote_n = f["VOTE_N"]
        self.onset_k = f["ONSET_K"]
        self.conf_min_q14 = f["CONF_MIN_Q14"]
        self.rest_gate_q4 = f["REST_GATE_Q4"]
        self.plausible = None       # device.plausible limits (device.model_plausible.load_plausible)
        self.conf_floor_q14 = ()    # per-class confidence floors (device.gate), () none
