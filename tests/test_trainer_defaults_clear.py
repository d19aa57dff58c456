"""trainer.defaults trains on this run's simulated recordings only."""

from trainer import defaults


def test_earlier_simulated_recordings_are_removed_and_others_kept(tmp_path):
    for sub in ("train", "test"):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / "sim_s01_k1001.npz").write_bytes(b"old subject")
        (tmp_path / sub / "mine.npz").write_bytes(b"a user's file")
    defaults.clear_recordings(tmp_path)
    for sub in ("train", "test"):
        assert sorted(p.name for p in (tmp_path / sub).iterdir()) == ["mine.npz"]
    defaults.clear_recordings(tmp_path / "absent")      # nothing there: nothing to do
