"""``PredictionWriter(overwrite=True)`` replaces only what it wrote: ``predictions.npz`` and the
challenge files of ``apolloscape/``; a file put there by hand stays, and is named."""

from __future__ import annotations

from pathlib import Path

from safecast.training.prediction import remove_own_outputs


def test_overwrite_deletes_only_the_writers_own_files(tmp_path: Path) -> None:
    challenge = tmp_path / "apolloscape"
    challenge.mkdir()
    own = ["a_result.txt", "a_gt.txt", "a_considered.txt"]
    for name in [*own, "mine.txt"]:
        (challenge / name).write_text("1 2 3 4 5\n")
    (tmp_path / "predictions.npz").write_bytes(b"npz")
    (tmp_path / "notes.md").write_text("mine")
    assert remove_own_outputs(tmp_path) == [challenge / "mine.txt"]
    assert sorted(p.name for p in challenge.iterdir()) == ["mine.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["apolloscape", "notes.md"]
    (challenge / "mine.txt").unlink()
    (challenge / "b_result.txt").write_text("")
    assert remove_own_outputs(tmp_path) == [] and not challenge.exists()
