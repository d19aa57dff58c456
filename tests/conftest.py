import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import mpy  # noqa: E402

# the tests' fake HAL and classifier (tests/standins/handfakes.py) and fake link
# (tests/standins/linkwire.py), importable as `handfakes` and `linkwire`; only these
# modules: standins/ also holds stand-in `machine` etc., never put on CPython's path
for _name in ("handfakes", "linkwire"):
    if _name not in sys.modules:
        import importlib.util
        _spec = importlib.util.spec_from_file_location(_name, Path(__file__).resolve().parent / "standins" / (_name + ".py"))
        sys.modules[_name] = importlib.util.module_from_spec(_spec)
        _spec.loader.exec_module(sys.modules[_name])

# `@pytest.mark.mcu` runs the test once per MicroPython target (mpy.TARGETS);
# `@pytest.mark.mcu(targets=mpy.UNIX)` restricts it (e.g. a test that needs
# stdin or files). The test calls `run_micropython` as usual, or takes the
# `mcu` fixture (the target's name); either way every `run_micropython` of the
# test body runs on that target (`_mcu_target` below instantiates the fixture
# for marker-only tests). A missing kit/qemu skips the board targets with the
# reason, unless MYOHAND_REQUIRE_MCU=1 (CI), where it fails.


def pytest_generate_tests(metafunc):
    m = metafunc.definition.get_closest_marker("mcu")
    if m is None:
        return
    targets = tuple(m.kwargs.get("targets", mpy.TARGETS))
    if "mcu" not in metafunc.fixturenames:      # marker-only test: parametrize it too
        metafunc.fixturenames.append("mcu")
    metafunc.parametrize("mcu", targets, indirect=True)


@pytest.fixture(autouse=True)
def _mcu_target(request):
    """A test marked `mcu` runs on its target even when it does not name the
    `mcu` fixture: the fixture is set up (target selected) before its body."""
    if request.node.get_closest_marker("mcu") is not None:
        request.getfixturevalue("mcu")
    yield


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
    try:
        yield target
    finally:
        mpy._current = "unix-x64"


@pytest.fixture(autouse=True)
def _slew_invariant():
    """Safety invariant over every test that runs the simulator: no servo
    command the device gave moved by more than the slew step per window
    (hal_sim.invariants.SlewChecker sees every write). Every checker made
    during the test is held and checked here, whether or not its World is
    still referenced (tests/test_invariants.py proves it)."""
    try:
        from hal_sim import invariants
    except ImportError:             # the simulator's extra is not installed
        yield
        return
    invariants.forget_all()
    yield
    invariants.check_all()
