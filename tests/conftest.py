import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import mpy  # noqa: E402

# `@pytest.mark.mcu` runs the test once per MicroPython target (mpy.TARGETS);
# `@pytest.mark.mcu(targets=mpy.UNIX)` restricts it (e.g. a test that needs
# stdin or files). The test calls `run_micropython` as usual, or takes the
# `mcu` fixture (the target's name). A missing kit/qemu skips the board
# targets with the reason, unless MYOHAND_REQUIRE_MCU=1 (CI), where it fails.


def pytest_generate_tests(metafunc):
    m = metafunc.definition.get_closest_marker("mcu")
    if m is None:
        return
    targets = tuple(m.kwargs.get("targets", mpy.TARGETS))
    if "mcu" not in metafunc.fixturenames:      # marker-only test: add the fixture
        metafunc.fixturenames.append("mcu")
    metafunc.parametrize("mcu", targets, indirect=True)


@pytest.fixture
def mcu(request):
    """Name of this test's MicroPython target; `run_micropython` runs there."""
    target = getattr(request, "param", "unix-x64")
    why = mpy.unavailable(target)
    if why:
        if os.environ.get("MYOHAND_REQUIRE_MCU") == "1":
            pytest.fail("MYOHAND_REQUIRE_MCU=1 but %s: %s" % (target, why))
        pytest.skip("%s: %s" % (target, why))
    mpy._current = target
    yield target
    mpy._current = "unix-x64"

