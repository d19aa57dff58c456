"""The simulator's slew checker cannot be skipped: a jump in a World that the
test no longer references still fails the test (tests/conftest.py checks
every checker made during the test, hal_sim.invariants holds them strongly)."""

import gc
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from device import hand_config as HC
from hal_sim import invariants

ROOT = Path(__file__).resolve().parent.parent
JUMP_DEG = 45


def _pulse_us(servo, deg):
    p0, p180 = HC.SERVO_PULSE_0_US[servo], HC.SERVO_PULSE_180_US[servo]
    return p0 + (p180 - p0) * deg // 180


def _jump_in_a_dropped_world(jump_deg=JUMP_DEG):
    """A 45 degree step of the fingers' commanded angle through a SimHAL on a
    World held only by this function's local variables."""
    from hal_sim.hal import SimHAL
    from hal_sim.world import World
    world = World(seed=1, subject="easy")
    hal = SimHAL(world)
    hal.servo_pulse_us(1, _pulse_us(1, 45))
    hal.servo_pulse_us(1, _pulse_us(1, 45 + jump_deg))


def test_a_jump_in_a_world_held_by_a_local_fails_the_teardown_check():
    _jump_in_a_dropped_world()
    gc.collect()                        # the World and its checker are unreferenced by the test
    with pytest.raises(invariants.InvariantViolation, match="slew step"):
        invariants.check_all()          # what tests/conftest.py runs after this test
    assert invariants.live_checkers() == []     # check_all forgot them: this test's teardown passes


def test_a_step_within_the_slew_step_passes_the_check():
    _jump_in_a_dropped_world(jump_deg=0)
    gc.collect()
    assert invariants.check_all() == 1  # one checker made, seen, no violation


INNER = """
import gc
from test_invariants import _jump_in_a_dropped_world

def test_jumps_and_asserts_nothing():
    _jump_in_a_dropped_world({jump})
    gc.collect()
"""


def _inner_pytest(tmp_path, jump):
    """Run a test that only makes the jump, under the real tests/conftest.py
    (loaded as a plugin), in a fresh pytest; (exit status, output)."""
    (tmp_path / "test_inner.py").write_text(textwrap.dedent(INNER.format(jump=jump)))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(ROOT / "tests")]))
    p = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "conftest", "-p", "no:cacheprovider",
                        "test_inner.py"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    return p.returncode, p.stdout + p.stderr


def test_the_conftest_fails_a_test_whose_dropped_world_jumped(tmp_path):
    rc, out = _inner_pytest(tmp_path, JUMP_DEG)
    assert rc != 0 and "jumped by more than the slew step" in out and "1 error" in out, out
    rc, out = _inner_pytest(tmp_path, 0)           # the same test without the jump passes
    assert rc == 0 and "1 passed" in out, out
