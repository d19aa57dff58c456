"""`Classifier.step` on MicroPython is the viper twin of `pipeline.step_python`
(`device/dsp/pipeline_viper.py`): fed the same frames, two classifiers give the
same class, confidence, window slot, window count, ring counters (write count,
window ends, overruns, lost), features and logits after every step, for every
kernel set, with the heap locked around each step: ready and not-ready
windows, the writer far ahead (skipped windows), windows torn while the
kernels read them (a kernel that lets the writer run meanwhile), and the
counters crossing their wrap at 2**30."""

import pytest

from mpy import kernel_impls, run_micropython

SCRIPT = r"""
import micropython
from array import array
from device.dsp import kernels, pipeline
from device.trained import weights
from device.model import load_model
from device.dsp.pipeline import Classifier

print("twin", Classifier.step is not pipeline.step_python)
model = load_model(weights)
START = (1 << 30) - 3000        # the counters cross 2**30 mid-run
frame = array("i", [0, 0, 0])

class Feed:
    # noise frames into one ring; two feeds give the same frames
    def __init__(self, ring):
        self.ring = ring
        self.seed = 7
        self.t = 0
        self.tear = 0           # frames the writer pushes while the kernels read

    def push(self, n):
        for _ in range(n):
            amp = 50 + 600 * ((self.t >> 8) % 4)
            for c in range(3):
                self.seed = (self.seed * 75 + 74) % 65537
                frame[c] = 2048 + self.seed % (2 * amp + 1) - amp
            self.ring.push_frame(frame)
            self.t += 1

def state(clf, c):
    r = clf.ring
    return (c, clf.confidence, clf.base, clf.windows, r.written, r._end, r._cur, r.overruns,
            r.lost, r.slot(), list(clf.feats), list(clf.out))

def tearing(clf, feed):
    # the classifier's kernel, with the writer running on while it reads
    def k(buf, s, p, out, kern=clf._feature, feed=feed):     # not a closure: no heap per call
        feed.push(feed.tear)
        kern(buf, s, p, out)
    clf._feature = k
    clf._k = (clf._k[0], k) + clf._k[2:]

# frames pushed before each step: none, one, a hop, two hops, the writer far
# ahead (windows skipped), "T" a hop and a window torn while the kernels read
PLAN = [64, 0, 1, 63, 64, 128, 0, 64, 300, 64, 64, "T", 64, 64, 1000, 64, "T", 0, 64, 2, 62, 64]

def run(impl, start):
    a = Classifier(model, impl)
    b = Classifier(model, impl)
    feeds = []
    for clf in (a, b):
        if start:
            clf.ring.start_at(start)
        f = Feed(clf.ring)
        f.push(model.window - model.hop)
        tearing(clf, f)
        feeds.append(f)
    steps = same = ran = 0
    for rep in range(3):
        for n in PLAN:
            tear = 0
            if n == "T":
                n, tear = model.hop, model.window + model.hop
            for f in feeds:
                f.push(n)
                f.tear = tear
            micropython.heap_lock()
            try:
                ca = pipeline.step_python(a)
                cb = b.step()
            finally:
                micropython.heap_unlock()
            steps += 1
            ran += ca >= 0
            same += state(a, ca) == state(b, cb)
    return steps, same, ran, a.ring.overruns, a.ring.written < (1 << 29)

for impl in kernels.IMPLS:
    for start in (0, START):
        print(impl, start > 0, *run(impl, start))
"""


@pytest.mark.mcu
def test_viper_step_equals_the_python_step(mcu):
    lines = run_micropython(SCRIPT).strip().splitlines()
    assert lines[0] == "twin True"
    seen = {}
    for ln in lines[1:]:
        impl, wrapped, steps, same, ran, overruns, low = ln.split()
        seen[impl, wrapped] = (steps, same, ran, overruns, low)
        assert steps == same == str(3 * 22)
        assert int(ran) >= 30 and int(overruns) >= 6     # windows ran, skips and tears counted
    impls = kernel_impls(mcu)
    assert sorted(seen) == sorted((i, w) for i in impls for w in ("False", "True"))
    for impl in impls:
        assert seen[impl, "True"][4] == "True"              # that run wrapped past 2**30
        assert seen[impl, "True"][:4] == seen[impl, "False"][:4]
