import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import pytest  # noqa: E402


@pytest.fixture(autouse=True)
def _slew_invariant():
    """Safety invariant over every test that runs the simulator: no servo
    command the device gave moved by more than the slew step per window
    (hal_sim.invariants.SlewChecker sees every write)."""
    try:
        from hal_sim import invariants
    except ImportError:             # the simulator's extra is not installed
        yield
        return
    invariants.forget_all()
    yield
    bad = [(c, c.violations[:5]) for c in invariants.live_checkers() if c.violations]
    invariants.forget_all()
    assert not bad, "servo commands jumped by more than the slew step: %r" % [v for _, v in bad]
