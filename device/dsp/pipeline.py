"""Window -> features -> network: the classifier the application loop calls.

`Classifier(model)` owns a `RingBuffer` sized from the model; the HAL pushes
raw frames into `clf.ring`, and `clf.step()` classifies the next window if one
is ready. Nothing is allocated per window.
"""

from array import array

from device.dsp import kernels
from device.dsp.features_td import P_SIZE
from device.ringbuf import RingBuffer

try:
    from device.dsp.pipeline_viper import step as _step_viper
except (ImportError, SyntaxError):      # CPython, CircuitPython: no viper
    _step_viper = None


def feature_params(model, stride):
    """What the model's feature kernel takes as `p`: an array('i') for the
    time-domain sets, an `FFTPlan` for fd8 (see the kernel modules)."""
    span = model.adc_max - model.adc_min
    if model.features == "fd8":
        from device.dsp.features_fd import FFTPlan     # here: a td3 board never loads fd8's code
        return FFTPlan(model.window, model.channels, model.feature_params, stride, span)
    p = array("i", bytes(4 * P_SIZE))
    p[0] = model.window
    p[1] = stride
    p[2] = model.channels
    p[3], p[4], p[5] = model.feature_params
    p[6] = span
    return p


class Classifier:
    """Classifies windows of `model.channels` x `model.window` raw counts.

    After a successful `step()`: `confidence` (Q14 softmax of the winner),
    `feats` (array('i'): the n_in raw features, then per-channel MAD, then
    per-channel clipped-sample counts), `activity` (memoryview: per-channel
    mean absolute deviation in Q4 counts), `clipped` (memoryview: per-channel
    samples of the window at ADC min or max), `logits` (`out[:n_out]`)."""

    def __init__(self, model, impl=None, capacity=0):
        impl = impl or kernels.DEFAULT
        if impl not in kernels.IMPLS:
            raise ValueError("no %r kernels here (have: %s)" % (impl, ", ".join(kernels.IMPLS)))
        self.impl = impl
        self.model = model
        self.ring = RingBuffer(model.channels, model.window, model.hop,
                               model.adc_min, model.adc_max, capacity)
        self.params = feature_params(model, self.ring.stride)
        self._buf = self.ring.buf
        self._n_out = model.n_out
        self._feature = kernels.get(impl, model.features)
        self._mlp = kernels.get(impl, "mlp")
        # kernels write n_in features, then each channel's MAD (Q4 counts), then
        # each channel's count of samples at an ADC rail
        ch = model.channels
        self.feats = array("i", bytes(4 * (model.n_in + 2 * ch)))
        self.activity = memoryview(self.feats)[model.n_in:model.n_in + ch]
        self.clipped = memoryview(self.feats)[model.n_in + ch:]
        self.out = array("i", bytes(4 * (2 * model.n_out + 1)))
        self.confidence = 0
        self.windows = 0
        self.base = 0
        # what `device.dsp.pipeline_viper.step` reads: ring geometry and n_out, then
        # kernels and arrays (a network that binds its arrays once: core, table)
        r = self.ring
        core, tab = kernels.bind_mlp(impl, model, self.feats, self.out)
        self._geom = array("i", (r._slack, r.window, r.capacity, r.hop, model.n_out,
                                 0 if tab is None else 1))
        self._k = (r, self._feature, self._buf, self.params, self.feats, self._mlp,
                   model, self.out, core, tab)

    def reset(self):
        """Drop buffered samples (after a stall, a fault or a mode change)."""
        self.ring.clear()


def step_python(self):
    """`Classifier.step()`: classify the next ready window: its class index,
    or -1 if none is ready or the window was overwritten while the kernels
    read it (torn: dropped and counted in `ring.overruns` / `ring.lost`).
    This is the definition (what CPython and CircuitPython run); where the
    port has viper, `Classifier.step` is its twin `device.dsp.pipeline_viper.step`
    (same results, tested equal)."""
    ring = self.ring
    s = ring.next_window()
    if s < 0:
        return -1
    self.base = s               # the window's first slot (device.safety.quality reads it)
    self._feature(self._buf, s, self.params, self.feats)
    if not ring.intact():
        return -1
    c = self._mlp(self.model, self.feats, self.out)
    self.confidence = self.out[self._n_out]
    w = self.windows
    self.windows = 0 if w == 0x3FFFFFFF else w + 1     # wraps below 2**30
    return c


Classifier.step = step_python if _step_viper is None else _step_viper
