"""Viper twin of `device.dsp.pipeline.step_python` (`Classifier.step`): the same
window, kernels, results and ring counters, without the per-window Python
around the kernels (~8 k instructions of a 28 k td3 window on a Cortex-M0).

It reads the ring's counters (`written`, `_w`, `_end`) as `next_window()`
does and advances them the same way; the rare paths (an overrun: the reader
skips to the newest window and counts; a torn window) call the ring's own
methods, so the skip-and-count rules have one definition. Ring geometry
and `n_out` come from the classifier's `_geom` array('i') [slack, window,
capacity, hop, n_out, network bound (0/1)]; kernels and arrays from its `_k` tuple (see
`device.dsp.pipeline.Classifier`). Counters stay below 2**30 (small ints);
nothing is allocated. MicroPython with the native emitter only: elsewhere
importing this module raises ImportError / SyntaxError.
"""

import micropython


@micropython.viper
def step(self) -> int:
    k = self._k                 # ring, feature, buf, params, feats, mlp, model, out, core, table
    g = ptr32(self._geom)
    ring = k[0]
    end = int(ring._end)
    lag = (int(ring.written) - end) & 0x3FFFFFFF
    if lag >= 0x20000000:       # not ready
        return -1
    if lag >= g[0]:             # the writer overwrote part of it: skip and count
        s = int(ring.next_window())
        end = int(ring._cur)
    else:
        s = int(ring._w) - lag - g[1]
        if s < 0:
            s += g[2]
        ring._cur = end
        e = end + g[3]          # end + hop mod 2**30 (never forms 2**30)
        if e > 0x3FFFFFFF:
            e = e - 0x3FFFFFFF - 1
        ring._end = e
    self.base = s
    feats = k[4]
    out = k[7]
    k[1](k[2], s, k[3], feats)
    d = (int(ring.written) - end) & 0x3FFFFFFF
    if d > g[0] and d < 0x20000000:     # torn: the ring counts it
        if not ring.intact():
            return -1
    if g[5]:
        c = int(k[8](k[9]))     # a network bound to its arrays: core(table)
    else:
        c = int(k[5](k[6], feats, out))
    o = ptr32(out)
    self.confidence = o[g[4]]
    w = int(self.windows)
    self.windows = 0 if w == 0x3FFFFFFF else w + 1
    return c
