"""Other people's recordings (`trainer convert`, host.tabular) fitted end to
end; files written with the user's umask; `record` refuses to overwrite;
the desktop packages import one way (device <- host <- hal_sim <- trainer);
the simulated subject follows scheduled prompts by sample index."""

import ast
import os
from pathlib import Path

import numpy as np
import pytest

from device import config
from host import tabular
from host.recording import Recording, load_recording, save_recording
from trainer import cli

ROOT = Path(__file__).resolve().parent.parent
CLASSES = ("rest", "open", "grasp")
FAST = ["--max-epochs", "40", "--trim-ms", "50", "--quiet", "--json"]


def gesture_emg(rng, k, n, channels=3):
    """Class k: channel k (mod C) loud, the others quiet (counts around 2048)."""
    std = np.full(channels, 15.0)
    if k:
        std[(k - 1) % channels] = 120.0
    return np.round(2048 + rng.normal(0, 1, (n, channels)) * std).astype(int)


def fit(argv, capsys):
    status = cli.main(argv)
    out, err = capsys.readouterr()
    assert status == 0, err
    import json
    return json.loads(out.strip().splitlines()[-1])


def test_csv_with_a_label_column_fits_end_to_end(tmp_path, capsys):
    rng = np.random.default_rng(1)
    rows = ["# recorded elsewhere; fs = 1000 Hz", "time,flexor,extensor,wrist,gesture"]
    t = 0
    for rep in range(3):
        for k, c in enumerate(CLASSES):
            for v in gesture_emg(rng, k, 1000):
                rows.append("%.3f,%d,%d,%d,%s" % (t / 1000, *v, c))
                t += 1
    (tmp_path / "emg.csv").write_text("\n".join(rows) + "\n")
    assert cli.main(["convert", str(tmp_path / "emg.csv"), "--out", str(tmp_path / "emg.npz")]) == 0
    capsys.readouterr()
    rec = load_recording(tmp_path / "emg.npz")
    assert rec.fs == 1000 and rec.channel_names == ("flexor", "extensor", "wrist")
    assert rec.n_samples == 9000 and len(rec.segment_starts) == 9
    assert list(rec.segment_repetition) == [0, 0, 0, 1, 1, 1, 2, 2, 2]
    assert [rec.class_names[rec.labels[s]] for s in rec.segment_starts[:3]] == list(CLASSES)
    r = fit(["fit", str(tmp_path / "emg.npz"), "--out", str(tmp_path / "w.py")] + FAST, capsys)
    assert r["validation_accuracy_device"] > 0.9


@pytest.mark.parametrize("layout", ["libemg", "names", "subfolders"])
def test_folder_of_per_gesture_files_fits_end_to_end(layout, tmp_path, capsys):
    rng = np.random.default_rng(2)
    src = tmp_path / "src"
    src.mkdir()
    for rep in range(3):
        for k, c in enumerate(CLASSES):
            x = gesture_emg(rng, k, 1000) - 2048          # signed counts, e.g. a 16-bit ADC
            if layout == "libemg":
                f = src / ("C_%d_R_%d.csv" % (k, rep))
            elif layout == "names":
                f = src / ("%s_%d.tsv" % (c, rep))
            else:
                (src / c).mkdir(exist_ok=True)
                f = src / c / ("%d.csv" % rep)
            np.savetxt(f, x, fmt="%d", delimiter="\t" if f.suffix == ".tsv" else ",")
    extra = ["--classes", ",".join(CLASSES)] if layout == "libemg" else []
    out = tmp_path / "all.npz"
    assert cli.main(["convert", str(src), "--fs", "1000", "--out", str(out)] + extra) == 0
    capsys.readouterr()
    rec = load_recording(out)
    assert rec.n_samples == 9000 and rec.adc_min == -32768 and rec.class_names == CLASSES
    assert len(rec.gaps()) == 8                      # files never joined into one window
    reps = {(rec.class_names[rec.labels[s]], int(r)) for s, r in
            zip(rec.segment_starts, rec.segment_repetition)}
    assert reps == {(c, r) for c in CLASSES for r in range(3)}
    r = fit(["fit", str(out), "--out", str(tmp_path / "w.py")] + FAST, capsys)
    assert r["validation_accuracy_device"] > 0.9


def test_ambiguous_tables_are_refused(tmp_path):
    (tmp_path / "a.csv").write_text("x,y\n1,2\n3,4\n")
    (tmp_path / "b.csv").write_text("x,y,z\n1,2,3\n3,4,5\n")
    with pytest.raises(tabular.TabularError, match="columns"):
        tabular.convert([tmp_path], fs=1000)           # a.csv and b.csv disagree
    (tmp_path / "b.csv").write_text("label,class,y\nrest,rest,1\n")
    with pytest.raises(tabular.TabularError, match="several label columns"):
        tabular.convert([tmp_path / "b.csv"], fs=1000)
    (tmp_path / "c.csv").write_text("t,y,label\n0,1,rest\n0.001,1,rest\n0.003,1,rest\n")
    with pytest.raises(tabular.TabularError, match="not evenly spaced"):
        tabular.convert([tmp_path / "c.csv"])


def test_files_get_the_users_umask(tmp_path):
    from trainer import export
    rec = Recording(np.full((10, 1), 2048), 2000, np.zeros(10, dtype=np.int8))
    old = os.umask(0o027)
    try:
        save_recording(tmp_path / "r.npz", rec)
        qm = export.from_module(__import__("device.trained.weights", fromlist=["x"]))
        export.write_weights_module(tmp_path / "w.py", qm)
    finally:
        os.umask(old)
    assert (tmp_path / "r.npz").stat().st_mode & 0o777 == 0o640
    assert (tmp_path / "w.py").stat().st_mode & 0o777 == 0o640


def test_record_refuses_to_overwrite_unless_forced(tmp_path):
    import argparse
    from trainer import record
    out = tmp_path / "day1.npz"
    out.write_bytes(b"old")
    args = argparse.Namespace(reps=1, seconds=1.0, samples_per_frame=32, rest_seconds=None,
                              baud=921600, out=str(out), force=False, port="x", gestures=None)
    with pytest.raises(record.RecordError, match="--force"):
        record._check_args(args)
    args.force = True
    record._check_args(args)
    assert out.read_bytes() == b"old"


def _imports(pkg):
    found = set()
    for f in (ROOT / pkg).rglob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                found |= {(f.name, a.name.split(".")[0]) for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                found.add((f.name, node.module.split(".")[0]))
    return found


@pytest.mark.parametrize("pkg,above", [("device", {"host", "hal_sim", "trainer"}),
                                       ("host", {"hal_sim", "trainer"}),
                                       ("hal_sim", {"trainer"})])
def test_packages_import_one_way(pkg, above):
    bad = sorted((f, m) for f, m in _imports(pkg) if m in above)
    assert not bad, "%s imports a package above it: %s" % (pkg, bad)


def test_trainer_recording_still_re_exports_the_format():
    import host.recording
    import trainer.recording
    assert trainer.recording.Recording is host.recording.Recording
    assert trainer.recording.load_recordings is host.recording.load_recordings


def test_world_follows_scheduled_gestures_by_sample():
    from hal_sim.world import World
    w = World(seed=3, fs=config.FS_HZ)
    w.set_gesture("rest")
    w.schedule_gesture(1000, "grasp")
    w.schedule_gesture(1500, "rest")
    w.schedule_gesture(10, "open")                       # earlier: applied in sample order
    seen = []
    while w.t < 2000:
        w.advance(96)                                   # blocks that straddle the changes
        seen.append((w.t, w.gesture))
    trans = [(t, g) for t, g in w.transitions if t > 0]
    names = config.CLASS_NAMES
    assert [(t, names[g]) for t, g in trans] == [(10, "open"), (1000, "grasp"), (1500, "rest")]


def test_recorder_schedules_every_prompt_by_sample_index():
    """A simulated board gets each prompt ahead with the sample index where its
    segment starts, so the subject's timing does not depend on the desktop's."""
    from trainer.record import make_plan, schedule_prompts

    class FakeLink:
        sent = []

        def sim_gesture(self, text):
            self.sent.append(text)

    classes = ["rest", "open", "grasp"]
    plan = make_plan(["open", "grasp"], 2, 1.0, 0.5, 2000, classes)
    link = FakeLink()
    schedule_prompts(link, plan, 7)
    assert link.sent == ["rest@7", "open@1007", "rest@3007", "grasp@4007", "rest@6007", "open@7007",
                         "rest@9007", "grasp@10007", "rest@12007"]


def test_defaults_check_compares_accuracy_within_the_tolerance(tmp_path, monkeypatch):
    """`python -m trainer.defaults --check` logic, with the regeneration stubbed
    (the real one takes a minute: run it by hand or via readme_figures)."""
    import shutil
    from trainer import defaults

    def fake_regenerate(rec_dir, out_dir, quiet=False):
        from hal_sim.recordings import simulate_recording
        res = {}
        for fs, name, rate in defaults.TARGETS:
            test = defaults.rec_folder(rec_dir, rate) / "test"
            if not test.is_dir():
                test.mkdir(parents=True)
                save_recording(test / "t.npz", simulate_recording(2001, reps=1, fs=rate))
            shutil.copy(ROOT / "device" / "trained" / name, Path(out_dir) / name)
            from trainer.evaluate import run_eval
            res[name] = run_eval(str(ROOT / "device" / "trained" / name), [str(test)])
        res["weights.py"]["test_accuracy_device"] -= shift["pp"] / 100
        return res

    shift = {"pp": 0.5}
    monkeypatch.setattr(defaults, "regenerate", fake_regenerate)
    ok, lines = defaults.check(ROOT / "device" / "trained", tolerance=1.0)
    assert ok and "bytes identical" in lines[0] and "-0.50 points" in lines[0]
    shift["pp"] = 1.5
    ok, lines = defaults.check(ROOT / "device" / "trained", tolerance=1.0)
    assert not ok and "FAIL" in lines[0] and "ok" in lines[1]
