"""Every command's user mistakes: one line on stderr naming the problem,
exit status 2, no traceback, nothing written; Ctrl-C: one line, 130.

The table walks every command: `trainer fit/eval/compare/record/monitor/
convert`, `python -m hal_sim`, `python -m trainer.bench`, `trainer.gen_luts`,
`trainer.defaults`, `benchmarks/compare_3dc.py`, `benchmarks/readme_figures.py`.
Each runs in-process (its `main(argv)`), checked before any long work: the
whole table runs in seconds, and no case opens a port that exists.
"""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from device import config
from host.recording import Recording, save_recording

ROOT = Path(__file__).resolve().parent.parent
DATA_3DC = ROOT.parent / "shared" / "datasets" / "3dc"
NOPE = "/nonexistent-dir-myohand"


def _script(rel):
    spec = importlib.util.spec_from_file_location("script_" + Path(rel).stem, ROOT / rel)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _main(tool):
    if tool == "trainer":
        from trainer import cli
        return cli.main
    if tool == "hal_sim":
        from hal_sim.__main__ import main
        return main
    if tool in ("trainer.bench", "trainer.gen_luts", "trainer.defaults"):
        return importlib.import_module(tool).main
    return _script(tool).main


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    rng = np.random.default_rng(0)
    n = 4000
    labels = np.repeat(np.arange(4) % 2, n // 4).astype(np.int8)
    rec = Recording(np.clip(2048 + rng.normal(0, 50, (n, 3)), 0, 4095).astype(np.uint16), 2000,
                    labels, class_names=config.CLASS_NAMES)
    save_recording(d / "rec.npz", rec)
    (d / "w.py").write_text((ROOT / "device" / "trained" / "weights.py").read_text())
    (d / "syntax.py").write_text("N_IN = (\n")
    signed = Recording(np.clip(rng.normal(0, 300, (n, 3)), -32768, 32767).astype(np.int16), 2000,
                       labels, class_names=config.CLASS_NAMES)
    save_recording(d / "signed.npz", signed)
    from trainer.fit import run_fit
    run_fit([str(d / "signed.npz")], out=str(d / "signed.py"), validation="none", max_epochs=5,
            trim_ms=0)
    (d / "empty.py").write_text("X = 1\n")
    (d / "exists.npz").write_bytes(b"x")
    (d / "nofs.csv").write_text("a,b,label\n1,2,rest\n3,4,open\n")
    (d / "fs.csv").write_text("# fs = 1000\na,b,label\n1,2,rest\n3,4,open\n")
    (d / "ints.csv").write_text("a,b,label\n1,2,0\n3,4,1\n")
    (d / "float.csv").write_text("a,b\n0.1,0.2\n0.3,0.4\n")
    (d / "ragged.csv").write_text("a,b\n1,2\n3\n")
    (d / "text.csv").write_text("a,b,who\n1,2,x\n3,4,y\n")
    return d


# (tool, argv with {name} = a file of the fixture and {tmp} = a fresh folder, expected text)
CASES = [
    # trainer (no command / unknown)
    ("trainer", [], "required"),
    ("trainer", ["bogus"], "invalid choice"),
    # trainer fit
    ("trainer", ["fit"], "required"),
    ("trainer", ["fit", "{tmp}/missing.npz", "--out", "{tmp}/w.py"], "no such file"),
    ("trainer", ["fit", "{rec.npz}", "--out", NOPE + "/w.py"], "does not exist"),
    ("trainer", ["fit", "{rec.npz}", "--out", "{tmp}/w.txt"], "must end in .py"),
    ("trainer", ["fit", "{rec.npz}", "--out", "{tmp}"], "is a folder"),
    ("trainer", ["fit", "{rec.npz}", "--out", "{tmp}/w.py", "--plot", NOPE + "/cm.png"], "does not exist"),
    ("trainer", ["fit", "{rec.npz}", "--out", "{tmp}/w.py", "--plot", "{tmp}/cm.xyz"], "image format"),
    ("trainer", ["fit", "{rec.npz}", "--out", "{tmp}/w.py", "--features", "fd8", "--window", "130"],
     "power-of-two"),
    ("trainer", ["fit", "{rec.npz}", "--out", "{tmp}/w.py", "--window", "1"], "--window must be"),
    ("trainer", ["fit", "{rec.npz}", "--out", "{tmp}/w.py", "--hop", "0"], "--hop must be"),
    ("trainer", ["fit", "{rec.npz}", "--out", "{tmp}/w.py", "--window", "abc"], "invalid int"),
    ("trainer", ["fit", "{rec.npz}", "--out", "{tmp}/w.py", "--features", "xx"], "invalid choice"),
    ("trainer", ["fit", "{rec.npz}", "--out", "{tmp}/w.py", "--channels", ""], "--channels"),
    ("trainer", ["fit", "{rec.npz}", "--out", "{tmp}/w.py", "--channels", "auto:x"], "auto:K"),
    ("trainer", ["fit", "{rec.npz}", "--out", "{tmp}/w.py", "--channels", "0,9"], "index 9"),
    ("trainer", ["fit", "{fs.csv}", "--out", "{tmp}/w.py"], "trainer convert"),
    ("trainer", ["fit", "{w.py}", "--out", "{tmp}/w.py"], "not a recording"),
    ("trainer", ["fit", "{exists.npz}", "--out", "{tmp}/w.py"], "exists.npz"),
    ("trainer", ["fit", "{rec.npz}", "--out", "{tmp}/w.py", "--max-epochs", "1"], "--max-epochs"),
    ("trainer", ["fit", "{rec.npz}", "--out", "{tmp}/w.py", "--trim-ms", "-1"], "--trim-ms"),
    ("trainer", ["fit", "{rec.npz}", "--out", "{tmp}/w.py", "--lr", "0"], "--lr"),
    ("trainer", ["fit", "{rec.npz}", "--test", "{tmp}/none.npz", "--out", "{tmp}/w.py"], "no such file"),
    # trainer refit
    ("trainer", ["refit"], "required"),
    ("trainer", ["refit", "{rec.npz}", "{w.py}", "--out", "{tmp}/n.py"], "not a weights module"),
    ("trainer", ["refit", "{w.py}", "{tmp}/missing.npz", "--out", "{tmp}/n.py"], "no such file"),
    ("trainer", ["refit", "{w.py}", "{rec.npz}", "--out", "{tmp}/n.py"], "too short"),
    ("trainer", ["refit", "{w.py}", "{rec.npz}", "--out", "{w.py}", "--force"], "OLD_WEIGHTS"),
    # trainer eval
    ("trainer", ["eval", "{rec.npz}", "{w.py}"], "weights module comes first"),
    ("trainer", ["eval", "{tmp}/missing.py", "{rec.npz}"], "no such weights module"),
    ("trainer", ["eval", "{w.py}", "{tmp}/missing.npz"], "no such file"),
    ("trainer", ["eval", "{syntax.py}", "{rec.npz}"], "not valid Python"),
    ("trainer", ["eval", "{empty.py}", "{rec.npz}"], "empty.py"),
    ("trainer", ["eval", "{w.py}", "{rec.npz}", "--plot", NOPE + "/cm.png"], "does not exist"),
    ("trainer", ["eval", "{w.py}"], "required"),
    # trainer compare
    ("trainer", ["compare", "{rec.npz}", "--window", "130"], "power-of-two"),
    ("trainer", ["compare", "{tmp}/missing.npz"], "no such file"),
    ("trainer", ["compare", "{rec.npz}", "--channels", "auto:0"], "auto:0"),
    # trainer record (no port is ever opened: the options fail first, or the port does not exist)
    ("trainer", ["record", "--out", "{tmp}/r.npz"], "--port"),
    ("trainer", ["record", "--port", NOPE + "/tty", "--out", "{tmp}/r.npz"], "cannot open port"),
    ("trainer", ["record", "--port", "x", "--out", "{exists.npz}"], "--force"),
    ("trainer", ["record", "--port", "x", "--out", NOPE + "/r.npz"], "does not exist"),
    ("trainer", ["record", "--port", "x", "--out", "{tmp}/r.npz", "--reps", "0"], "--reps"),
    ("trainer", ["record", "--port", "x", "--out", "{tmp}/r.npz", "--seconds", "0"], "--seconds"),
    ("trainer", ["record", "--port", "x", "--out", "{tmp}/r.npz", "--rest-seconds", "-1"], "--rest-seconds"),
    ("trainer", ["record", "--port", "x", "--out", "{tmp}/r.npz", "--samples-per-frame", "300"],
     "--samples-per-frame"),
    ("trainer", ["record", "--port", "x", "--out", "{tmp}/r.npz", "--gestures", "open,,grasp"], "--gestures"),
    ("trainer", ["record", "--port", "x", "--out", "{tmp}/r.npz", "--gestures", "rest,open"], "rest"),
    ("trainer", ["record", "--port", "", "--out", "{tmp}/r.npz"], "--port"),
    ("trainer", ["record", "--port", "x", "--out", "{tmp}/r.npz", "--direct", "-1"], "--direct"),
    ("trainer", ["record", "--port", "x", "--out", "{tmp}/r.npz", "--gestures", "open,grasp",
                 "--direct", "2"], "--direct"),
    # trainer monitor
    ("trainer", ["monitor"], "--port"),
    ("trainer", ["monitor", "--port", NOPE + "/tty", "--snapshot", "{tmp}/m.png"], "cannot open port"),
    ("trainer", ["monitor", "--port", "x", "--seconds", "0"], "--seconds"),
    ("trainer", ["monitor", "--port", "x", "--snapshot", NOPE + "/m.png"], "does not exist"),
    ("trainer", ["monitor", "--port", "x", "--snapshot", "{tmp}/m.xyz"], "image format"),
    ("trainer", ["monitor", "--port", "x", "--mode", "fast"], "invalid choice"),
    ("trainer", ["monitor", "--port", "x", "--span", "-1"], "--span"),
    # trainer convert
    ("trainer", ["convert", "{tmp}/missing.csv", "--out", "{tmp}/o.npz"], "no such file"),
    ("trainer", ["convert", "{nofs.csv}", "--out", "{tmp}/o.npz"], "--fs"),
    ("trainer", ["convert", "{fs.csv}", "--out", "{exists.npz}"], "--force"),
    ("trainer", ["convert", "{fs.csv}", "--out", "{tmp}/o.txt"], ".npz"),
    ("trainer", ["convert", "{fs.csv}", "--fs", "2000", "--out", "{tmp}/o.npz"], "file says 1000"),
    ("trainer", ["convert", "{ints.csv}", "--fs", "1000", "--out", "{tmp}/o.npz"], "--classes"),
    ("trainer", ["convert", "{float.csv}", "--fs", "1000", "--label", "open", "--out", "{tmp}/o.npz"],
     "--scale"),
    ("trainer", ["convert", "{ragged.csv}", "--fs", "1000", "--label", "open", "--out", "{tmp}/o.npz"],
     "columns"),
    ("trainer", ["convert", "{text.csv}", "--fs", "1000", "--label", "open", "--out", "{tmp}/o.npz"],
     "not numeric"),
    ("trainer", ["convert", "{fs.csv}", "--label", "open", "--label-column", "label", "--out",
                 "{tmp}/o.npz"], "not both"),
    ("trainer", ["convert", "{fs.csv}", "--fs", "-1", "--out", "{tmp}/o.npz"], "--fs"),
    ("trainer", ["convert", "{fs.csv}", "--adc-range", "5", "--out", "{tmp}/o.npz"], "--adc-range"),
    ("trainer", ["convert", "{fs.csv}", "--classes", "rest", "--out", "{tmp}/o.npz"], "not one of the classes"),
    # python -m hal_sim
    ("hal_sim", ["--block", "0"], "--block"),
    ("hal_sim", ["--block", "9999"], "--block must be 1.."),
    ("hal_sim", ["--script", ""], "--script is empty"),
    ("hal_sim", ["--script", "grasp"], "gesture:seconds"),
    ("hal_sim", ["--seconds", "0"], "--seconds"),
    ("hal_sim", ["--speed", "0"], "--speed"),
    ("hal_sim", ["--seed", "x"], "invalid int"),
    ("hal_sim", ["--bogus"], "unrecognized"),
    ("hal_sim", ["--weights", "{rec.npz}"], "not a weights module"),
    ("hal_sim", ["--weights", "{syntax.py}"], "cannot load weights"),
    ("hal_sim", ["--weights", "{signed.py}"], "ADC counts -32768..32767"),
    ("hal_sim", ["--board-pty", "--weights", "{signed.py}"], "ADC counts -32768..32767"),
    ("hal_sim", ["--replay", "{tmp}/missing.npz"], "no such recording"),
    ("hal_sim", ["--replay", "{rec.npz}", "--replay-channels", "0,0,1"], "twice"),
    ("hal_sim", ["--replay", "{rec.npz}", "--replay-channels", "0,1,"], "--replay-channels"),
    ("hal_sim", ["--replay", "{rec.npz}", "--replay-channels", "2,1,0"], "trained on electrodes 0,1,2"),
    ("hal_sim", ["--replay-channels", "0,1,2"], "need --replay"),
    ("hal_sim", ["--replay", "{rec.npz}", "--script", "rest:1"], "exclude"),
    ("hal_sim", ["--plot", NOPE + "/t.png"], "does not exist"),
    ("hal_sim", ["--object-closure", "2"], "--object-closure"),
    ("hal_sim", ["--live", "--interpreter", "micropython"], "--live"),
    ("hal_sim", ["--live", "--board-pty"], "trainer monitor"),
    ("hal_sim", ["--live", "--snapshot", NOPE + "/s.png"], "does not exist"),
    # the other scripts
    ("trainer.bench", ["--window", "x"], "invalid int"),
    ("trainer.bench", ["--hop", "0"], "--hop"),
    ("trainer.gen_luts", ["--bogus"], "unrecognized"),
    ("trainer.gen_luts", ["--out", NOPE + "/luts.py"], "does not exist"),
    ("trainer.defaults", ["--tolerance", "-1"], "--tolerance"),
    ("trainer.defaults", ["--out-dir", NOPE], "not a folder"),
    ("benchmarks/compare_3dc.py", ["--participants", "13"], "13 outside 1..12"),
    ("benchmarks/compare_3dc.py", ["--participants", "x"], "--participants"),
    ("benchmarks/readme_figures.py", ["--only", "bogus"], "unknown section"),
    ("benchmarks/readme_figures.py", ["--runs", "0"], "--runs"),
]


def _fill(argv, files, tmp):
    names = {p.name: str(p) for p in files.iterdir()}
    names["tmp"] = str(tmp)
    out = []
    for a in argv:
        for k, v in names.items():
            a = a.replace("{%s}" % k, v)
        out.append(a)
    return out


@pytest.mark.parametrize("tool,argv,expect", CASES,
                         ids=["%s %s" % (t, " ".join(a)) for t, a, _ in CASES])
def test_bad_invocation_is_one_line_and_status_2(tool, argv, expect, files, tmp_path, capsys):
    before = sorted(os.listdir(tmp_path))
    status = _main(tool)(_fill(argv, files, tmp_path))
    out, err = capsys.readouterr()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert status == 2, (status, out, err)
    assert len(lines) == 1, err
    assert "Traceback" not in err and expect in lines[0], lines[0]
    assert sorted(os.listdir(tmp_path)) == before          # nothing written


def test_every_command_is_in_the_table():
    from trainer import cli
    tested = {a[0] for t, a, _ in CASES if t == "trainer" and a}
    assert set(cli.COMMANDS) <= tested
    tools = {t for t, _, _ in CASES}
    assert {"hal_sim", "trainer.bench", "trainer.gen_luts", "trainer.defaults",
            "benchmarks/compare_3dc.py", "benchmarks/readme_figures.py"} <= tools


@pytest.mark.skipif(not (DATA_3DC / "p01_train.npz").is_file(), reason="3DC data absent")
@pytest.mark.parametrize("tool,argv,expect", [
    ("trainer.bench", ["--channels", "0,3,99"], "index 99"),
    ("benchmarks/compare_3dc.py", ["--participants", "1", "--channels", "0,3,99"], "index 99"),
])
def test_bad_channels_on_3dc_before_any_fit(tool, argv, expect, capsys):
    status = _main(tool)(argv)
    err = capsys.readouterr().err
    assert status == 2 and len(err.strip().splitlines()) == 1 and expect in err


@pytest.mark.parametrize("tool,target", [("trainer", "trainer.cli.build_parser"),
                                         ("hal_sim", "hal_sim.__main__._main")])
def test_ctrl_c_is_one_line_and_130(tool, target, monkeypatch, capsys):
    """Ctrl-C during startup (e.g. the torch import of `fit`) or the work."""
    def interrupted(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(target, interrupted)
    status = _main(tool)(["fit", "x.npz", "--out", "w.py"] if tool == "trainer" else ["--fast"])
    err = capsys.readouterr().err
    assert status == 130 and len(err.strip().splitlines()) == 1 and "interrupted" in err


def test_help_and_light_commands_do_not_import_torch():
    code = ("import sys\nfrom trainer import cli\n"
            "for c in (None, 'eval', 'record', 'monitor', 'convert'):\n"
            "    cli.build_parser(c)\n"
            "sys.exit('torch' in sys.modules)\n")
    assert subprocess.run([sys.executable, "-c", code], cwd=ROOT).returncode == 0
    p = subprocess.run([sys.executable, "-m", "trainer.cli", "--help"], cwd=ROOT, capture_output=True,
                       text=True)
    assert p.returncode == 0 and all(c in p.stdout for c in ("fit", "eval", "monitor", "convert"))


def test_gen_luts_help_does_not_rewrite_the_tables(tmp_path):
    luts = ROOT / "device" / "dsp" / "luts.py"
    stamp = luts.stat().st_mtime_ns
    p = subprocess.run([sys.executable, "-m", "trainer.gen_luts", "--help"], cwd=ROOT,
                       capture_output=True, text=True)
    assert p.returncode == 0 and "usage" in p.stdout and luts.stat().st_mtime_ns == stamp
    out = tmp_path / "luts.py"
    assert subprocess.run([sys.executable, "-m", "trainer.gen_luts", "--out", str(out)], cwd=ROOT,
                          capture_output=True).returncode == 0
    assert out.read_text() == luts.read_text()
    assert subprocess.run([sys.executable, "-m", "trainer.gen_luts", "--check"], cwd=ROOT,
                          capture_output=True).returncode == 0
