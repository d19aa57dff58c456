"""trainer fit --select: per-user choice of feature set and hidden width by the
cross-validated control cost on the TRAIN data only (no 3DC needed)."""

import pytest

from tests.test_online_replay import _recording
from trainer import fit
from trainer.recording import save_recording


@pytest.fixture(scope="module")
def train(tmp_path_factory):
    d = tmp_path_factory.mktemp("sel")
    save_recording(d / "s_train.npz", _recording(1))
    return d / "s_train.npz"


def test_parse_candidates():
    assert fit.parse_candidates("td3:10, hudgins4:20,td:10") == (("td3", 10), ("hudgins4", 20))
    for bad in ("td3", "td3:0", "foo:10", "td3:x", "td3:65", ""):
        with pytest.raises(ValueError):
            fit.parse_candidates(bad)


def test_select_writes_the_lowest_cv_cost(train, tmp_path, monkeypatch):
    seen = []
    real = fit.run_fit

    def spy(tr, te, out, **kw):
        seen.append((tuple(tr), tuple(te), kw["feature_set"], kw["hidden"]))
        return real(tr, te, out, **kw)

    monkeypatch.setattr(fit, "run_fit", spy)
    out = tmp_path / "w.py"
    r = fit.run_fit_select([str(train)], (), str(out), candidates=(("td3", 10), ("hudgins4", 4)),
                           channels="all", progress=False, model_kind="net")
    assert [s[2:] for s in seen] == [("td3", 10), ("hudgins4", 4)]
    assert all(s[1] == () for s in seen)                 # no test data in the choice
    sel = r["selection"]
    assert sel["candidates"] == ["td3:10", "hudgins4:4"]
    best = min(range(2), key=lambda i: (sel["cv_cost"][i], i))
    assert sel["chosen"] == sel["candidates"][best]
    assert sel["paper_cv_cost"] == sel["cv_cost"][0]
    assert r["feature_set"] == ("td3", "hudgins4")[best] and r["hidden"] == (10, 4)[best]
    from device.model import load_model
    from trainer.export import load_weights_module
    m = load_model(load_weights_module(out))
    assert m.features == r["feature_set"] and m.n_hidden == r["hidden"]
    assert r["out"] == str(out)
    assert "selected by cross-validated control cost" in fit.report_text(r)


def test_cli_select_bad_value_is_one_line(tmp_path, capsys, train):
    from trainer import cli
    assert cli.main(["fit", str(train), "--out", str(tmp_path / "w.py"), "--select", "td3:abc"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--select" in err[0]
    assert not (tmp_path / "w.py").exists()


def test_model_cv_bad_arguments_exit_2(tmp_path, capsys):
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parent.parent / "benchmarks" / "model_cv.py"
    spec = importlib.util.spec_from_file_location("model_cv", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--configs", "td3:x", "--data", str(tmp_path)]) == 2
    assert mod.main(["--data", str(tmp_path)]) == 2          # no *_train.npz there
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("benchmarks/model_cv.py: error:") for e in err)
