"""The experiment matrix: toy ablation table, kill-and-restart, submitit's local launcher,
the compare table, and the seed statistics."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from safecast.cli import main
from safecast.reporting.docs_tables import engine as published
from safecast.reporting.frame import cells_frame, spread
from safecast.reporting.matrix_tables import paired, seed_markdown
from safecast.reporting.records import Cell
from tests.tiny_config import REPO, write_tiny_config

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def cache(sumo_cache: Path) -> Path:
    return sumo_cache


def _results(root: Path, method: str, seed: int) -> dict:
    return json.loads((root / method / f"seed{seed}" / "results.json").read_text())


def _checkpoint(root: Path, method: str, seed: int) -> Path:
    """The checkpoint a cell tested (its record holds it relative to the cell's folder)."""
    folder = root / method / f"seed{seed}"
    return (folder / _results(root, method, seed)["best_checkpoint"]).resolve()


def test_toy_matrix_writes_the_table(tmp_path: Path, cache: Path) -> None:
    config = write_tiny_config(tmp_path, cache)
    root = tmp_path / "ablation"
    main(["ablation", "--config", str(config), "--methods", "D,G", "--seeds", "0,1",
          "--root", str(root)])  # fmt: skip
    table = (root / "ablation.md").read_text().splitlines()
    assert table[0] == "| Horizon (s) | Method D | Method G | Constant velocity |"
    rows = [line for line in table if line.startswith("| ") and line[2].isdigit()]
    assert [r.split(" | ")[0] for r in rows] == ["| 1", "| 2", "| 3", "| 4", "| 5"]
    assert " ± " in rows[0] and " %)" in rows[0]
    assert any(line.startswith("| AVG |") for line in table)
    assert "seeds, p " in table[table.index(next(t for t in table if "paired" in t))]
    csv = (root / "ablation.csv").read_text().splitlines()
    assert csv[0] == "method,label,seed,fold,row,metric,value"  # the tidy results frame
    cells = {tuple(line.split(",")[:3:2]) for line in csv[1:]}
    assert cells == {(m, s) for m in "DG" for s in "01"}
    assert (root / "ablation.png").read_bytes()[:4] == b"\x89PNG"
    for method in "DG":
        for seed in (0, 1):
            cell = root / method / f"seed{seed}"
            assert (cell / "checkpoints" / "last.ckpt").exists()
            assert list((cell / "csv").glob("version_*/metrics.csv"))
            assert _results(root, method, seed)["status"] == "done"
            guf = _results(root, method, seed)["guf"]  # the tested weights' noise
            assert set(guf) == {"intention", "safety"} and len(guf["safety"]["sigma"]) == 4
    assert _results(root, "G", 0)["model"] != _results(root, "G", 1)["model"]
    page = (root / "ablation.html").read_text()
    assert "Method D" in page and "data:image/png;base64," in page
    for method in "DG":
        for seed in (0, 1):
            link = f"{method}/seed{seed}/report.html"
            assert f'href="{link}"' in page
            cell_page = (root / link).read_text()
            assert "rmse_avg" in cell_page and "Constant velocity" in cell_page


def test_killed_matrix_restarts_where_it_stopped(tmp_path: Path, cache: Path) -> None:
    config = write_tiny_config(tmp_path, cache, max_epochs=2)
    root = tmp_path / "ablation"
    base = [sys.executable, "-m", "safecast.cli", "ablation", "--config", str(config),
            "--methods", "D,G", "--seeds", "0", "--root", str(root)]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(REPO), "WANDB_MODE": "offline"}
    killer = ["--trainer.callbacks+=tests.callbacks.KillAtStep",
              "--trainer.callbacks.step=6", "--trainer.callbacks.root_contains=/G/"]  # fmt: skip
    killed = subprocess.run([*base, *killer], cwd=REPO, env=env, capture_output=True, text=True)
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-3000:]
    finished = root / "D" / "seed0" / "results.json"
    stamp = finished.stat().st_mtime_ns
    assert not (root / "G" / "seed0" / "results.json").exists()
    assert (root / "G" / "seed0" / "checkpoints" / "last.ckpt").exists()

    again = subprocess.run(base, cwd=REPO, env=env, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr[-3000:]
    assert finished.stat().st_mtime_ns == stamp  # the finished cell was not redone
    assert _results(root, "G", 0)["status"] == "done"

    straight = tmp_path / "straight"
    main(["ablation", "--config", str(config), "--methods", "G", "--seeds", "0",
          "--root", str(straight)])  # fmt: skip
    assert _results(straight, "G", 0)["model"] == _results(root, "G", 0)["model"]


def test_submitit_local_launcher_runs_a_cell(tmp_path: Path, cache: Path) -> None:
    pytest.importorskip("submitit")
    config = write_tiny_config(tmp_path, cache)
    root = tmp_path / "ablation"
    main(["ablation", "--config", str(config), "--methods", "G", "--seeds", "0",
          "--root", str(root), "--launcher", "submitit", "--cluster", "local"])  # fmt: skip
    assert _results(root, "G", 0)["status"] == "done"
    assert list((root / "submitit").glob("*_result.pkl"))


def test_failing_cell_is_recorded_and_others_run(tmp_path: Path, cache: Path) -> None:
    config = write_tiny_config(tmp_path, cache)
    root = tmp_path / "ablation"
    with pytest.raises(SystemExit) as stop:
        main(["ablation", "--config", str(config), "--methods", "G,small", "--seeds", "0",
              "--root", str(root), "--model.net.config.ablation", "A"])  # fmt: skip
    assert stop.value.code == 1  # a scheduler sees the failure
    failed = _results(root, "small", 0)
    assert failed["status"] == "failed" and "full model only" in failed["error"]
    assert (root / "small" / "seed0" / "error.txt").exists()
    assert "Failed cells" in (root / "ablation.md").read_text()


def test_compare_table(tmp_path: Path, cache: Path) -> None:
    config = write_tiny_config(tmp_path, cache)
    root = tmp_path / "compare"
    main(["compare", "--config", str(config), "--root", str(root)])
    lines = (root / "compare.md").read_text().splitlines()
    assert lines[0] == "| Model | 1 | 2 | 3 | 4 | 5 | AVG | parameters | ms / 128-batch |"
    labels = [line.split(" | ")[0] for line in lines[2:7]]
    assert labels == [
        "| SafeCast", "| SafeCast (small)", "| CS-LSTM", "| CS-LSTM (CV anchor)",
        "| Constant velocity",
    ]  # fmt: skip
    assert "| 194,954 |" in lines[4] and "| 194,954 |" in lines[5]
    text = "\n".join(lines)
    assert "| Model | RSS violations, forecast (%) | collisions, forecast (%) |" in text
    assert "Every row is scored with the same RSS limits, the data's: a_max " in text
    cells = [_results(root, m, 0) for m in ("safecast", "small", "cslstm", "cslstm_cv")]
    assert all(c["scoring_rss"] == cells[0]["scoring_rss"] for c in cells)
    timing = json.loads((root / "compare.json").read_text())
    assert set(timing["models"]) == {"safecast", "small", "cslstm", "cslstm_cv"}
    assert timing["models"]["cslstm"]["parameters"] == 194_954 and timing["code"]["commit"]
    docs = published.render(tmp_path, "compare", "compare", {})  # the docs' copy, from records
    assert text.startswith(docs[: docs.index("\nRecords: `compare`, 4 of 4 cells finished")])


def _fake(values: dict[str, list[float]]) -> list[tuple[Cell, dict]]:
    metrics = {f"rmse_{h}s": float(h) for h in range(1, 6)}
    return [
        (Cell(method, seed), {
            "model": {**metrics, "rmse_avg": v},
            "constant_velocity": {**metrics, "rmse_avg": 9.0},
        })
        for method, seeds in values.items()
        for seed, v in enumerate(seeds)
    ]  # fmt: skip


def test_seed_statistics_and_the_paired_verdict() -> None:
    values = {"G": [1.0, 1.1, 1.2], "C": [1.5, 1.62, 1.69], "D": [0.9, 1.2, 1.25]}
    done = _fake(values)
    spreads = spread(cells_frame(done), "rmse_avg", by="seed")
    assert spreads["mean"]["G"] == pytest.approx(1.1)
    assert spreads["std"]["G"] == pytest.approx(0.1)
    g, c, d = ({0: dict(enumerate(seeds))} for seeds in values.values())
    steady, noisy = paired(c, g), paired(d, g)
    assert steady.delta_pct == pytest.approx(100 * (1.6033333 / 1.1 - 1), rel=1e-4)
    assert steady.worse == 3 and steady.holds
    assert noisy.worse == 2 and not noisy.holds
    text = seed_markdown(done, "G")
    assert (
        "1.100 ± 0.100" in text and "worse in 3/3 seeds, p < 0.001" in text and ": worse |" in text
    )
    assert "worse in 2/3 seeds" in text and ": within seed noise" in text
    assert Cell("G", 2).name == "G-seed2"


def test_the_seed_table_pairs_an_ensemble_by_its_mean_not_seed_by_seed() -> None:
    """An ensemble's cell averages several of its base's seeds: the ensemble's mean is paired
    with the base's (one pair, so no verdict), never seed by seed with the base's seeds of the
    same numbers (here seeds 0 and 1 of ``ensemble2`` average the base's seeds 0–3)."""
    values = {"safecast": [1.0, 1.1, 1.2, 1.3], "ensemble2": [0.9, 1.0]}
    text = seed_markdown(_fake(values), "safecast")
    assert "worse in 0/1 seeds, p = n/a: within seed noise" in text


def test_rescore_tests_the_source_cells_checkpoints_without_training(
    tmp_path: Path, cache: Path
) -> None:
    """``--rescore_from``: the same options give the source's test metrics exactly, from its
    checkpoint, with no training, and the GUF record of the cell that trained it; another
    evaluation option changes them; the record names the source relative to the matrix (alike in
    every clone) and its training budget; a cell missing from the source is recorded as failed,
    naming it."""
    config = write_tiny_config(tmp_path, cache)
    source = tmp_path / "ablation"
    common = ["ablation", "--config", str(config), "--methods", "G", "--seeds", "0"]
    main([*common, "--root", str(source)])
    same, other = tmp_path / "same", tmp_path / "other"
    main([*common, "--root", str(same), "--rescore_from", str(source)])
    rescored = _results(same, "G", 0)
    assert rescored["model"] == _results(source, "G", 0)["model"]
    assert _checkpoint(same, "G", 0) == _checkpoint(source, "G", 0)
    assert rescored["rescored"] and not (same / "G" / "seed0" / "checkpoints").exists()
    assert rescored["guf"] == _results(source, "G", 0)["guf"]  # the tested net's σ and history
    assert rescored["epochs"] == _results(source, "G", 0)["epochs"]  # what the source trained
    assert rescored["fingerprint"]["options"]["matrix.rescore_from"] == "../ablation"
    main([*common, "--root", str(other), "--rescore_from", str(source),
          "--model.evaluation.test_time_mirror", "true"])  # fmt: skip
    assert _results(other, "G", 0)["model"] != rescored["model"]
    missing = tmp_path / "missing"
    with pytest.raises(SystemExit) as stop:
        main([*common, "--seeds", "1", "--root", str(missing), "--rescore_from", str(source)])
    assert stop.value.code == 2
    failed = _results(missing, "G", 1)
    assert failed["status"] == "failed" and "G-seed1" in failed["error"]


def test_ensemble_cell_tests_its_base_seeds_together_without_training(
    tmp_path: Path, cache: Path
) -> None:
    """``ensemble2`` at seed 0: ``safecast`` seeds 0 and 1 are trained first (seed 1 although
    the matrix lists only seed 0), then tested as one ensemble, which trains nothing; its
    compare row counts both networks; re-testing it needs only the source's member cells."""
    config = write_tiny_config(tmp_path, cache)
    root = tmp_path / "compare"
    main(["compare", "--config", str(config), "--methods", "safecast,ensemble2", "--seeds", "0",
          "--root", str(root)])  # fmt: skip
    members = [_results(root, "safecast", seed) for seed in (0, 1)]
    ensemble = _results(root, "ensemble2", 0)
    assert ensemble["status"] == "done" and ensemble["rescored"]
    assert _checkpoint(root, "ensemble2", 0) == _checkpoint(root, "safecast", 0)
    assert ensemble["ensemble_members"] == [str(_checkpoint(root, "safecast", s)) for s in (0, 1)]
    assert not (root / "ensemble2" / "seed0" / "checkpoints").exists()
    assert all(ensemble["model"] != m["model"] for m in members)
    assert "guf" not in ensemble  # one σ per member: an ensemble records none
    assert ensemble["epochs"] == members[0]["epochs"]  # the members' budget
    first_table = (root / "compare.md").read_text().split("\n\n")[0].splitlines()
    rows = {
        line.split(" | ")[0][2:]: line.split(" | ")
        for line in first_table
        if line.startswith("| SafeCast")
    }
    params = {label: int(cells[-2].replace(",", "")) for label, cells in rows.items()}
    assert params["SafeCast (ensemble of 2 seeds)"] == 2 * params["SafeCast"]
    shutil.rmtree(root / "ensemble2")
    again = tmp_path / "again"
    main(["compare", "--config", str(config), "--methods", "ensemble2", "--seeds", "0",
          "--root", str(again), "--rescore_from", str(root)])  # fmt: skip
    assert _results(again, "ensemble2", 0)["model"] == ensemble["model"]


def test_changed_options_refuse_finished_and_interrupted_cells(
    tmp_path: Path, cache: Path, capsys
) -> None:
    """A finished cell is reused only under the options it ran with, an interrupted one resumed
    only under them; otherwise the matrix stops before training anything, naming the cells and
    the changed options, and ``--rerun true`` runs them again."""
    config = write_tiny_config(tmp_path, cache)
    root = tmp_path / "ablation"
    common = ["ablation", "--config", str(config), "--seeds", "0", "--root", str(root)]
    main([*common, "--methods", "D,G"])
    first = _results(root, "G", 0)
    assert first["fingerprint"]["options"]["model.optimizer.init_args.lr"] == 0.001
    assert not Path(first["best_checkpoint"]).is_absolute()
    (root / "D" / "seed0" / "results.json").unlink()  # D as if killed after its last epoch
    stamp = (root / "G" / "seed0" / "checkpoints" / "last.ckpt").stat().st_mtime_ns
    lr = "model.optimizer.init_args.lr"
    changed = [*common, "--methods", "D,G", f"--{lr}", "0.05", "--trainer.max_epochs", "2"]
    with pytest.raises(SystemExit):
        main(changed)
    text = " ".join(capsys.readouterr().out.split())
    assert "2 cell(s) ran with other options" in text and "G-seed0" in text
    assert "model.optimizer.init_args.lr: 0.001 → 0.05" in text and "its last.ckpt" in text
    assert "--rerun true" in text
    assert (root / "G" / "seed0" / "checkpoints" / "last.ckpt").stat().st_mtime_ns == stamp
    assert json.loads((root / "matrix.json").read_text())["argv"][-1] != "2"
    main([*changed, "--rerun", "true"])
    again = _results(root, "G", 0)
    assert again["fingerprint"]["options"][lr] == 0.05 and again["epochs"] == 2
    assert _results(root, "D", 0)["status"] == "done"


def test_records_are_read_from_another_working_directory(
    tmp_path: Path, cache: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    config = write_tiny_config(tmp_path, cache)
    source = tmp_path / "source"
    quiet = ["--trainer.logger", "false"]  # wandb's service, started elsewhere, keeps its cwd
    main(["ablation", "--config", str(config), "--methods", "G", "--seeds", "0",
          "--root", str(source), *quiet])  # fmt: skip
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    main(["ablation", "--config", str(config), "--methods", "G", "--seeds", "0",
          "--root", "again", "--rescore_from", str(source), *quiet])  # fmt: skip
    assert _results(elsewhere / "again", "G", 0)["model"] == _results(source, "G", 0)["model"]


def test_kfold_with_too_few_recordings_stops_before_training(
    tmp_path: Path, cache: Path, capsys
) -> None:
    config = write_tiny_config(tmp_path, cache)
    root = tmp_path / "kfold"
    with pytest.raises(SystemExit):
        main(["kfold", "--config", str(config), "--folds", "5", "--root", str(root)])
    text = " ".join(capsys.readouterr().out.split())
    assert "data.folds = 5 needs at least 5 recordings; found 1" in text
    assert not root.exists()


def test_kfold_ablation_runs_a_fold_subset_and_gives_paired_verdicts(
    tmp_path: Path, cache: Path
) -> None:
    config = write_tiny_config(tmp_path, cache)
    root = tmp_path / "ablation"
    subset = ["--folds", "3", "--fold_subset", "1,2", "--data.init_args.fold_by", "vehicle"]
    main(["ablation", "--config", str(config), "--methods", "D,G", "--seeds", "0", *subset,
          "--root", str(root)])  # fmt: skip
    for method in "DG":
        assert not (root / method / "seed0" / "fold0").exists()
        for fold in (1, 2):
            record = json.loads(
                (root / method / "seed0" / f"fold{fold}" / "results.json").read_text()
            )
            assert record["status"] == "done" and record["fold"] == fold
            assert record["machine"]["torch"] and record["code"]["version"]
    table = (root / "ablation.md").read_text()
    assert "| Method D |" in table and "| Method G |" in table
    verdict = [line for line in table.splitlines() if line.startswith("| Method D | ")][-1]
    assert verdict.count("|") == 8 and "/2 |" in verdict  # paired over the 2 folds run
