"""The `mcu` marker itself: a marked test body runs on its target, whether or
not it names the `mcu` fixture (a marker-only test must not fall back to x86-64)."""

import pytest

from mpy import run_micropython

def _probe():
    out = run_micropython("import sys\nprint('PROBE', sys.platform, 64 if sys.maxsize > 1 << 40 else 32)")
    return [ln.split()[1:] for ln in out.splitlines() if ln.startswith("PROBE")][0]


@pytest.mark.mcu
def test_marker_only_test_runs_on_its_target(request):
    target = request.node.callspec.params["mcu"]
    platform, bits = _probe()
    if target == "unix-x64":
        assert (platform, bits) == ("linux", "64")
    elif target == "unix-i386":
        assert (platform, bits) == ("linux", "32")
    else:                           # an emulated board: not the unix port, 32-bit words
        assert platform != "linux" and bits == "32", (target, platform, bits)


@pytest.mark.mcu
def test_mcu_fixture_names_the_target(mcu, request):
    assert mcu == request.node.callspec.params["mcu"]
    platform, bits = _probe()
    assert bits == ("64" if mcu == "unix-x64" else "32")
