"""The smaller deploy-journey items: a missing extra is one line naming it
(simulated by an import hook in a subprocess), convert's cell errors, class
order and hints, the simulator's summary and fault names, errors that name
files rather than internal modules, a LICENSE matching pyproject.toml."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from host import tabular
from host.recording import Recording, save_recording

ROOT = Path(__file__).resolve().parent.parent

BLOCK = r"""
import sys, importlib.abc
BLOCK = set(sys.argv[1].split(","))
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] in BLOCK:
            raise ModuleNotFoundError("No module named %r" % name, name=name)
        return None
sys.meta_path.insert(0, Block())
for m in list(sys.modules):
    if m.split(".")[0] in BLOCK:
        del sys.modules[m]
tool = sys.argv[2]
if tool == "trainer":
    from trainer import cli
    sys.exit(cli.main(sys.argv[3:]))
if tool == "hal_sim":
    from hal_sim.__main__ import main
    sys.exit(main(sys.argv[3:]))
"""


def _without(modules, tool, *argv, cwd=None):
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    env.pop("DISPLAY", None)
    return subprocess.run([sys.executable, "-c", BLOCK, modules, tool, *argv], capture_output=True, text=True,
                          env=env, cwd=cwd or ROOT, timeout=300)


@pytest.mark.parametrize("modules,argv,expect", [
    ("torch", ["fit", "--help"], "install myohand[train] for trainer fit (torch is missing)"),
    ("torch", ["compare", "x.npz"], "install myohand[train] for trainer compare (torch is missing)"),
    ("serial", ["record", "--port", "/dev/null", "--out", "{tmp}/r.npz"],
     "install myohand[link] for trainer record (pyserial is missing)"),
    ("serial", ["monitor", "--port", "/dev/null", "--snapshot", "{tmp}/m.png"],
     "install myohand[link] for trainer monitor (pyserial is missing)"),
])
def test_missing_extra_is_one_line_naming_it(modules, argv, expect, tmp_path):
    r = _without(modules, "trainer", *[a.replace("{tmp}", str(tmp_path)) for a in argv])
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2, r.stderr
    assert len(lines) == 1 and expect in lines[0] and "Traceback" not in r.stderr, r.stderr


def test_simulator_plot_without_matplotlib_is_one_line(tmp_path):
    r = _without("matplotlib", "hal_sim", "--fast", "--quiet", "--seconds", "1", "--plot", str(tmp_path / "p.png"))
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "matplotlib" in lines[0] and "Traceback" not in r.stderr


def test_extras_named_in_pyproject():
    text = (ROOT / "pyproject.toml").read_text()
    from host import extras
    for extra, _ in set(extras.EXTRA_OF.values()):
        assert "\n%s = [" % extra in text, extra


def test_license_is_mit_like_pyproject():
    assert 'license = { text = "MIT" }' in (ROOT / "pyproject.toml").read_text()
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License") and "WITHOUT WARRANTY OF ANY KIND" in text


# --- convert ---
def _csv(tmp_path, text, name="emg.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("cell,shown", [("", "an empty cell"), ("x", "'x'")])
def test_convert_bad_cell_names_row_line_and_column(tmp_path, cell, shown):
    p = _csv(tmp_path, "# fs = 1000\nEMG_1,EMG_2,label\n1,2,rest\n3,%s,open\n5,6,open\n" % cell)
    with pytest.raises(tabular.TabularError) as e:
        tabular.convert([str(p)])
    msg = str(e.value)
    assert "data row 2 (line 4), column 'EMG_2': %s is not a number" % shown in msg
    assert "--label-column" not in msg          # the old, wrong hint


def test_convert_text_column_still_suggests_label_column(tmp_path):
    p = _csv(tmp_path, "# fs = 1000\nEMG_1,who\n1,x\n3,y\n")
    with pytest.raises(tabular.TabularError, match=r"is not numeric \(no cell holds a number\); if it holds the gestures give --label-column who"):
        tabular.convert([str(p)])


def test_convert_empty_label_cell_is_an_error(tmp_path):
    p = _csv(tmp_path, "# fs = 1000\na,b,label\n1,2,rest\n3,4,\n5,6,open\n")
    with pytest.raises(tabular.TabularError, match=r"data row 2 \(line 4\): the label column 'label' is empty"):
        tabular.convert([str(p)])


def test_convert_keeps_the_recording_class_order(tmp_path):
    """A 3DC-style recording (classes rest, open, grasp, wrist_flexion,
    wrist_extension; segments in the order rest, flexion, extension, grasp,
    open) written as a table converts back with the same class order."""
    names = ("rest", "open", "grasp", "wrist_flexion", "wrist_extension")
    order = [0, 3, 4, 2, 1] * 2
    rows = ["# fs = 1000", "a,b,label"] + ["%d,%d,%s" % (k, k, names[k]) for k in order for _ in range(5)]
    p = _csv(tmp_path, "\n".join(rows) + "\n")
    rec, notes = tabular.convert([str(p)])
    assert rec.class_names == names


def test_fit_names_convert_classes_when_a_test_file_lacks_a_gesture(tmp_path):
    from trainer.evaluate import FitError, common_format
    full = _csv(tmp_path, "# fs = 1000\na,label\n" + "".join("1,%s\n" % g for g in ("rest", "open", "grasp")),
                "train.csv")
    part = _csv(tmp_path, "# fs = 1000\na,label\n" + "".join("1,%s\n" % g for g in ("rest", "grasp")), "test.csv")
    a, _ = tabular.convert([str(full)])
    b, _ = tabular.convert([str(part)])
    a.path, b.path = "train.npz", "test.npz"
    with pytest.raises(FitError) as e:
        common_format([a, b])
    assert "--classes rest,open,grasp" in str(e.value)
    c, _ = tabular.convert([str(part)], class_names=["rest", "open", "grasp"])
    c.path = "test.npz"
    assert common_format([a, c]) is a


# --- the simulator ---
def test_simulator_help_lists_the_fault_types(capsys):
    from hal_sim.__main__ import build_parser
    from hal_sim import signal_faults
    text = " ".join(build_parser().format_help().split())
    for t in signal_faults.TYPES:
        assert t in text


def test_simulator_summary_names_weights_subject_seed_and_typical_range(capsys):
    from hal_sim.__main__ import main
    from hal_sim.subjects import DEFAULT_SUBJECT
    assert main(["--fast", "--quiet", "--seed", "3", "--seconds", "4"]) == 0
    out = capsys.readouterr().out
    assert "session: weights device/trained/weights.py (shipped default), subject %s, seed 3" % DEFAULT_SUBJECT in out
    assert "typical for the shipped weights on subject %s" % DEFAULT_SUBJECT in out
    assert "decision accuracy 77-87 %" in out and "hold windows 0-0" in out


def test_simulator_fault_report_names_the_injected_fault(capsys):
    from hal_sim.__main__ import main
    assert main(["--fast", "--quiet", "--seconds", "8", "--fault", "flat:ch0@3s+2s"]) == 0
    out = capsys.readouterr().out
    assert "injected fault flat:ch0@3s+2s (flat on channel 0 from 3.0 s for 2.0 s)" in out
    for ln in out.splitlines():
        if "diagnosis" in ln:
            assert "not the injected type" in ln


def test_edited_weights_error_names_the_file_not_a_module(tmp_path, capsys):
    from hal_sim.__main__ import main
    w = tmp_path / "mine.py"
    w.write_text((ROOT / "device" / "trained" / "weights.py").read_text().replace("HOP = 64", "HOP = 32"))
    assert main(["--fast", "--quiet", "--weights", str(w)]) == 2
    err = capsys.readouterr().err
    assert str(w) in err and "checksum mismatch" in err and "hal_sim_weights_" not in err
    assert len(err.strip().splitlines()) == 1


def test_board_pty_repeats_its_script_for_a_later_monitor():
    """After a recording (or at any time) `trainer monitor --sim-script` sends
    an empty gesture: the simulated board's subject follows the built-in script,
    repeated, so 30-60 s into the stream it still moves (not flat rest)."""
    from test_record import start_board, stop
    from trainer import link as L
    board, pty = start_board("--fast")
    fs = 2000
    try:
        link = L.Link(pty)
        link.hello()
        link.sim_gesture("")
        link.start_stream(32)
        got, n = [], 0
        t_end = 60 * fs
        while n < t_end:
            for c in link.poll():
                got.append(np.asarray(c.counts))
                n += len(got[-1])
        link.stop_stream()
        link.close()
    finally:
        stop(board)
    x = np.concatenate(got)[30 * fs:60 * fs].astype(float)
    x -= x.mean(axis=0)
    blocks = x[: (len(x) // 1000) * 1000].reshape(-1, 1000, x.shape[1])
    rms = np.sqrt((blocks ** 2).mean(axis=(1, 2)))
    assert rms.max() > 3 * rms.min(), rms       # gestures and rests, not flat rest


def test_monitor_hints_at_sim_script_on_a_simulated_board(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    import argparse
    from test_record import start_board, stop
    from trainer.monitor import run_monitor
    board, pty = start_board("--fast")
    try:
        a = argparse.Namespace(port=pty, mode="stream", seconds=1.0, snapshot=str(tmp_path / "m.png"), span=1.0,
                               samples_per_frame=32, baud=921600, sim_script=False)
        assert run_monitor(a) == 0
    finally:
        stop(board)
    assert "add --sim-script" in capsys.readouterr().out


def test_readme_first_screen_keeps_the_two_commands_and_lists_the_extras():
    text = (ROOT / "README.md").read_text()
    first = text[:text.index("## Layout")]
    assert ("    python3 -m venv .venv && . .venv/bin/activate && pip install -e '.[sim]' && "
            "python -m hal_sim --fast") in first.splitlines()[:12]
    assert ("    python3 -m venv .venv && . .venv/bin/activate && pip install -e '.[test]' && "
            "python -m pytest -q") in first.splitlines()[:16]
    rows = [ln.split("|")[1].strip().strip("`") for ln in first.splitlines() if ln.startswith("| `")]
    assert rows == ["sim", "train", "link", "board", "test"]
    pyproject = (ROOT / "pyproject.toml").read_text()
    for extra in rows:
        assert "\n%s = [" % extra in pyproject
    assert "**From your recording to your board**" in first and "First boot" in first
