"""The README's quickstart ("From your recording to your board"), every
command as written, end to end on the simulated board in a clean folder
(benchmarks/deploy_journey.py runs the same steps and times them)."""

import importlib.util
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
pytest.importorskip("matplotlib")        # trainer monitor's snapshot (first-boot step)
pytest.importorskip("mpremote")


def _journey():
    spec = importlib.util.spec_from_file_location("deploy_journey", ROOT / "benchmarks" / "deploy_journey.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_quickstart_block_is_the_documented_journey():
    cmds = _journey().quickstart_commands()
    assert [shlex.split(c)[0] for c in cmds] == ["python", "trainer", "trainer", "python", "python", "cd"]
    assert "--board-pty" in cmds[0] and cmds[0].endswith("&")
    assert "--board" in shlex.split(cmds[2]) and "--weights" in shlex.split(cmds[3])
    assert cmds[4].startswith("python -m boards.build ") and "mpremote cp" in cmds[5]


def test_quickstart_runs_end_to_end(tmp_path):
    j = _journey()
    lines = []
    res = j.journey(str(tmp_path), log=lines.append, all_boards=False)
    steps = {s["name"]: s["ok"] for s in res["steps"]}
    assert steps == {"board": True, "record": True, "fit": True, "sim": True, "build": True, "copy": True,
                     "first-boot": True}, "\n".join(lines) + "\n" + str(res["detail"])
    assert 0.0 <= res["sim_accuracy"] <= 1.0
    fit = res["detail"]["fit"]
    assert "fitted for pico; runs on: pico, pico2, pico2-riscv, sim" in fit
    out = fit.splitlines()
    assert len(out) <= 30 and max(len(ln) for ln in out) <= 200, [ln for ln in out if len(ln) > 200] or fit  # short
    assert "total" in res["detail"]["build"] and "of the board's 1441792-byte filesystem" in res["detail"]["build"]
    assert (tmp_path / "board_fs" / "device" / "trained" / "weights.mpy").is_file()
    assert (tmp_path / "board_fs" / "main.py").is_file()
