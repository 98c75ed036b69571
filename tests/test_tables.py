"""Results tables regenerated from committed records (``safecast tables``): the repository's
tables agree with their records, and a changed record makes its table stale."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from safecast.cli import main
from safecast.core.errors import ConfigError
from safecast.models.safecast import SafeCast, SafeCastConfig, parameter_table
from safecast.reporting.docs_tables import claims
from safecast.reporting.docs_tables import engine as published
from safecast.reporting.matrix_tables import Paired, averaged, paired
from safecast.reporting.records import METHODS, finished_cells, matrix_cells, pooled_cells
from safecast.reporting.tables import BLOCK_LABELS

REPO = Path(__file__).resolve().parents[1]


def _cell(folder: Path, model: dict[str, float], cv: dict[str, float], commit: str) -> None:
    folder.mkdir(parents=True)
    record = {
        "status": "done", "model": model, "constant_velocity": cv, "mean_velocity": cv,
        "wall_s": 60.0, "code": {"commit": commit, "dirty": False, "version": "0"},
    }  # fmt: skip
    (folder / "results.json").write_text(json.dumps(record))


def _rendered(repo: Path, document: str, *markers: str) -> str:
    """``document`` (under ``repo``) holding an empty table per marker, refreshed and read."""
    path = repo / document
    path.write_text("".join(f"<!-- table {m} -->\n<!-- /table -->\n" for m in markers))
    published.refresh(repo)
    return path.read_text()


def _kfold_repo(root: Path) -> Path:
    """A repository with one document holding one k-fold table of 2 methods × 2 folds."""
    records = root / "docs" / "results" / "toy"
    records.mkdir(parents=True)
    spec = {"methods": ["G", "D"], "seeds": [0], "folds": 2}
    (records / "matrix.json").write_text(json.dumps(spec))
    for fold, (g, d) in enumerate([(1.0, 1.2), (2.0, 2.5)]):
        cv = {"rmse_1s": 3.0, "rmse_avg": 3.0, "ade": 3.0, "fde": 3.0}
        for method, value in (("G", g), ("D", d)):
            model = {"rmse_1s": value, "rmse_avg": value, "ade": value, "fde": value}
            _cell(records / method / "seed0" / f"fold{fold}", model, cv, f"c0ffee{fold}")
    (root / "README.md").write_text(
        "# toy\n\n<!-- table kfold docs/results/toy reference=G -->\nold\n<!-- /table -->\nend\n"
    )
    return root


def test_the_repository_tables_match_their_records() -> None:
    assert published.refresh(REPO, check=True) == []
    assert published.undeclared_tables(REPO)[0] == []


def test_a_table_of_numbers_no_record_makes_must_be_declared(tmp_path: Path) -> None:
    (tmp_path / "docs").mkdir()
    (tmp_path / "README.md").write_text("# toy\n\n| a | b |\n|---|---|\n| x | 1.5 |\n")
    (tmp_path / "docs" / "log.md").write_text(
        "text\n<!-- hand-copied: an old log -->\n| a |\n|---|\n| 3 % |\n\n"
        "| file | what |\n|---|---|\n| x | y |\n"
    )
    assert published.undeclared_tables(tmp_path) == (["README.md:3"], 1)
    with pytest.raises(SystemExit):
        main(["tables", "--repo", str(tmp_path), "--check", "true"])


def test_refresh_writes_the_table_and_then_it_is_current(tmp_path: Path) -> None:
    repo = _kfold_repo(tmp_path)
    assert published.refresh(repo, check=True) == ["README.md: kfold docs/results/toy"]
    assert "old" in (repo / "README.md").read_text()
    published.refresh(repo)
    text = (repo / "README.md").read_text()
    assert text.startswith("# toy\n\n<!-- table kfold") and text.endswith("<!-- /table -->\nend\n")
    assert "| Method G | 1.500 ± 0.707 |" in text  # G's mean ± std over its 2 folds
    assert "| Method D | 1.850 | +23.3 % | 2/2 |" in text  # 3.7 / 3 − 1, worse in both folds
    assert text.index("Method D") < text.index("CV (last two points)")
    assert "c0ffee0, c0ffee1" in text  # the commits the records mix
    assert published.refresh(repo, check=True) == []


def test_a_changed_record_makes_its_table_stale(tmp_path: Path) -> None:
    repo = _kfold_repo(tmp_path)
    published.refresh(repo)
    path = repo / "docs" / "results" / "toy" / "D" / "seed0" / "fold1" / "results.json"
    record = json.loads(path.read_text())
    record["model"]["rmse_avg"] = 2.4
    path.write_text(json.dumps(record))
    assert published.refresh(repo, check=True) == ["README.md: kfold docs/results/toy"]
    with pytest.raises(SystemExit) as stop:
        main(["tables", "--repo", str(repo), "--check", "true"])
    assert stop.value.code == 1


def test_collect_copies_records_only(tmp_path: Path) -> None:
    repo = _kfold_repo(tmp_path / "repo")
    matrix = tmp_path / "matrix"
    shutil.copytree(repo / "docs" / "results" / "toy", matrix)
    (matrix / "G" / "seed0" / "fold0" / "checkpoints").mkdir()
    (matrix / "G" / "seed0" / "fold0" / "checkpoints" / "last.ckpt").write_bytes(b"x")
    written = published.copy_records(matrix, tmp_path / "copy")
    assert len(written) == 5 and not list((tmp_path / "copy").rglob("*.ckpt"))
    with pytest.raises(ConfigError, match="expected a matrix folder"):
        published.copy_records(tmp_path / "copy" / "G", tmp_path / "other")


def test_a_broken_record_is_named(tmp_path: Path) -> None:
    repo = _kfold_repo(tmp_path)
    (repo / "docs" / "results" / "toy" / "matrix.json").write_text("{\n  nope")
    with pytest.raises(ConfigError, match=r"matrix.json, line 2: not JSON"):
        published.refresh(repo, check=True)


def test_headline_rows_come_from_their_records(tmp_path: Path) -> None:
    repo = _kfold_repo(tmp_path)
    run = repo / "docs" / "results" / "run"
    run.mkdir()
    (run / "results.json").write_text(json.dumps({
        "model": {"rmse_avg": 1.25}, "constant_velocity": {"rmse_avg": 3.5}}))  # fmt: skip
    (run / "run.json").write_text(json.dumps({"code": {"commit": "abc123"}}))
    rows = [
        {"what": "toy run", "records": "docs/results/run", "metric": "rmse_avg", "details": "d"},
        {"what": "toy k-fold", "records": "docs/results/toy", "method": "D", "metric": "rmse_avg",
         "details": "d"},
    ]  # fmt: skip
    (repo / "docs" / "results" / "headline.json").write_text(json.dumps(rows))
    (repo / "docs" / "index.md").write_text(
        "<!-- table headline docs/results/headline.json -->\n<!-- /table -->\n"
    )
    published.refresh(repo)
    text = (repo / "docs" / "index.md").read_text()
    assert "| toy run | 1.250 | 3.500 | `docs/results/run` (abc123) | d |" in text
    assert "| toy k-fold | 1.850 ± 0.919 (2 folds) | 3.000 ± 0.000 (2 folds) |" in text


def test_cells_another_command_left_in_the_root_are_read(tmp_path: Path) -> None:
    repo = _kfold_repo(tmp_path)
    records = repo / "docs" / "results" / "toy"
    cv = {"rmse_1s": 3.0, "rmse_avg": 3.0, "ade": 3.0, "fde": 3.0}
    for fold, value in enumerate((0.9, 1.9)):
        model = {"rmse_1s": value, "rmse_avg": value, "ade": value, "fde": value}
        _cell(records / "G" / "seed1" / f"fold{fold}", model, cv, "c0ffee2")
    names = [c.name for c in matrix_cells(records)]
    assert names[:4] == ["G-seed0-fold0", "G-seed0-fold1", "D-seed0-fold0", "D-seed0-fold1"]
    assert set(names[4:]) == {"G-seed1-fold0", "G-seed1-fold1"}
    published.refresh(repo)
    assert "| Method G | 1.450 ± 0.707 |" in (repo / "README.md").read_text()  # seeds averaged


def test_a_method_with_other_seeds_is_paired_by_fold(tmp_path: Path) -> None:
    """An ensemble's one cell per fold against its members' seeds: paired by fold, each side
    averaged over its seeds."""
    repo = _kfold_repo(tmp_path)
    records = repo / "docs" / "results" / "toy"
    cv = {"rmse_1s": 3.0, "rmse_avg": 3.0, "ade": 3.0, "fde": 3.0}
    for fold, (g1, ens) in enumerate([(1.4, 1.1), (2.4, 2.1)]):
        for method, seed, value in (("G", 1, g1), ("ensemble2", 0, ens)):
            model = {"rmse_1s": value, "rmse_avg": value, "ade": value, "fde": value}
            _cell(records / method / f"seed{seed}" / f"fold{fold}", model, cv, "c0ffee3")
    published.refresh(repo)
    text = (repo / "README.md").read_text()
    # G per fold: (1.0 + 1.4) / 2 = 1.2 and (2.0 + 2.4) / 2 = 2.2, mean 1.7; the ensemble 1.1
    # and 2.1, mean 1.6: 1.6 / 1.7 − 1 = −5.9 %, better in both folds
    row = (
        "| SafeCast (ensemble of 2 seeds) | 1.600 | -5.9 % | 0/2 | < 0.001 "
        "| fold (seeds averaged) |"
    )
    assert row in text


def test_budget_table_pairs_the_cells_both_budgets_finished(tmp_path: Path) -> None:
    for name, epochs, values in (("short", 10, (1.0, 1.2)), ("long", 30, (0.8, 1.1))):
        records = tmp_path / "docs" / "results" / name
        records.mkdir(parents=True)
        methods = ["G", "D"] if name == "short" else ["G", "D", "F"]
        (records / "matrix.json").write_text(
            json.dumps({"methods": methods, "seeds": [0], "folds": 5})
        )
        cv = {"rmse_avg": 3.0}
        for method, value in zip(("G", "D"), values, strict=True):
            _cell(records / method / "seed0" / "fold0", {"rmse_avg": value}, cv, name)
            path = records / method / "seed0" / "fold0" / "results.json"
            path.write_text(json.dumps({**json.loads(path.read_text()), "epochs": epochs}))
    (tmp_path / "README.md").write_text(
        "<!-- table budget docs/results/short,docs/results/long -->\n<!-- /table -->\n"
    )
    published.refresh(tmp_path)
    text = (tmp_path / "README.md").read_text()
    assert "| Method | fold | AVG, 10 epochs | AVG, 30 epochs | change |" in text
    assert "| Method G | 0 | 1.000 | 0.800 | -20.0 % |" in text
    assert "| Method D | 0 | 1.200 | 1.100 | -8.3 % |" in text
    assert "10 epochs: G 1.000 < D 1.200; 30 epochs: G 0.800 < D 1.100" in text
    assert "2 of 10 cells finished" in text and "2 of 15 cells finished" in text
    assert published.refresh(tmp_path, check=True) == []


def test_budget_table_tells_reruns_at_one_budget_by_their_code(tmp_path: Path) -> None:
    for name, value in (("first", 1.0), ("rerun", 1.01)):
        records = tmp_path / "docs" / "results" / name
        records.mkdir(parents=True)
        spec = {"methods": ["G"], "seeds": [0], "folds": 5}
        (records / "matrix.json").write_text(json.dumps(spec))
        cell = records / "G" / "seed0" / "fold0"
        _cell(cell, {"rmse_avg": value}, {"rmse_avg": 3.0}, f"c0de{name}")
        path = cell / "results.json"
        path.write_text(json.dumps({**json.loads(path.read_text()), "epochs": 30}))
    (tmp_path / "README.md").write_text(
        "<!-- table budget docs/results/first,docs/results/rerun -->\n<!-- /table -->\n"
    )
    published.refresh(tmp_path)
    text = (tmp_path / "README.md").read_text()
    header = "| Method | fold | AVG, 30 epochs, code c0defirst | AVG, 30 epochs, code c0dererun |"
    assert header in text and "| Method G | 0 | 1.000 | 1.010 | +1.0 % |" in text


def test_budget_table_says_when_a_rerun_at_one_commit_is_identical(tmp_path: Path) -> None:
    """Same budget and commit: the columns are told apart by their folders, and a cell whose
    every test metric is equal says so (one that differs only beyond the table's digits does
    not)."""
    for name, extra in (("first", 0.25), ("again", 0.25), ("other", 0.2500001)):
        records = tmp_path / "docs" / "results" / name
        records.mkdir(parents=True)
        (records / "matrix.json").write_text(
            json.dumps({"methods": ["G"], "seeds": [0], "folds": 5})
        )
        cell = records / "G" / "seed0" / "fold0"
        _cell(cell, {"rmse_avg": 1.0, "ade": extra}, {"rmse_avg": 3.0}, "c0de")
        path = cell / "results.json"
        path.write_text(json.dumps({**json.loads(path.read_text()), "epochs": 30}))
    (tmp_path / "README.md").write_text(
        "<!-- table budget docs/results/first,docs/results/again -->\n<!-- /table -->\n\n"
        "<!-- table budget docs/results/first,docs/results/other -->\n<!-- /table -->\n"
    )
    published.refresh(tmp_path)
    first, second = (tmp_path / "README.md").read_text().split("\n\n<!-- table budget")[:2]
    assert "AVG, 30 epochs, code c0de (docs/results/again) |" in first
    assert "| Method G | 0 | 1.000 | 1.000 | none: every test metric identical |" in first
    assert "| Method G | 0 | 1.000 | 1.000 | +0.0 % |" in second


def test_claims_set_the_paper_beside_the_paired_change(tmp_path: Path) -> None:
    repo = _kfold_repo(tmp_path)
    spec = {
        "records": "docs/results/toy", "reference": "G",
        "paper": {"horizons_s": [1, 5], "rmse": {"G": [1.0, 3.0], "D": [1.1, 3.9]}},
        "claims": [{"method": "D", "claim": "worse"}, {"method": "F", "claim": "worse too"}],
    }  # fmt: skip
    (repo / "docs" / "results" / "claims.json").write_text(json.dumps(spec))
    text = _rendered(
        repo,
        "docs/ablation.md",
        "claims docs/results/claims.json",
        "folds docs/results/toy reference=G",
    )
    # the paper: 1.1 / 1.0 and 3.9 / 3.0, and 5.0 / 4.0 on the mean; here 3.7 / 3.0 on the
    # mean of the folds (the 1 s RMSE alike), both worse, two pairs: too wide to tell
    assert "| here: Δ RMSE at 1 s | here: Δ AVG |" in text
    assert "| Method D | worse | +10.0 %, +30.0 % | +25.0 % | +23.3 % | +23.3 % |" in text
    assert "| 2/2 | 0.258 | fold × seed | cannot be told |" in text
    assert "| Method F | worse too | — | — | — | — | — | 0/0 | — | — | not run yet |" in text
    assert "| Method D | 1.200 (+20.0 %) | 2.500 (+25.0 %) | 1.850 |" in text
    assert "| Method G | 1.000 | 2.000 | 1.500 |" in text
    assert published.refresh(repo, check=True) == []


def test_the_paper_table_and_claims_on_other_records(tmp_path: Path) -> None:
    repo = _kfold_repo(tmp_path)
    spec = {
        "records": "docs/results/none", "reference": "G",
        "paper": {"table": "Ablation (toy)", "horizons_s": [1, 5],
                  "rmse": {"G": [1.0, 3.0], "D": [1.1, 3.9]}},
        "claims": [{"method": "D", "claim": "worse"}],
    }  # fmt: skip
    (repo / "docs" / "results" / "claims.json").write_text(json.dumps(spec))
    text = _rendered(
        repo, "docs/ablation.md", "paper docs/results/claims.json",
        "claims docs/results/claims.json records=docs/results/toy",
    )  # fmt: skip
    assert (
        "| Horizon (s) | G | D |\n|---|---:|---:|\n| 1 | 1.00 | 1.10 |\n| 5 | 3.00 | 3.90 |" in text
    )
    assert "The paper's table: Ablation (toy)." in text
    assert (
        "| 2/2 | 0.258 | fold × seed | cannot be told |" in text
    )  # the toy records, not the spec's
    assert "Records: `docs/results/toy`" in text
    (repo / "docs" / "ablation.md").write_text(
        "<!-- table claims docs/results/claims.json -->\n<!-- /table -->\n"
    )
    with pytest.raises(ConfigError, match=r"no record folder .*docs/results/none"):
        published.refresh(repo)


def _fingerprint(root: Path, **changed: object) -> None:
    """Give every cell record under ``root`` the options a matrix records (its seed, fold and
    method's options, one shared learning rate), with ``changed`` on top."""
    for path in root.glob("*/seed*/fold*/results.json"):
        method, seed, fold = path.parts[-4], int(path.parts[-3][4:]), int(path.parts[-2][4:])
        options = {"seed_everything": seed, "data.init_args.fold": fold, "model.lr": 0.001}
        record = json.loads(path.read_text())
        record["fingerprint"] = {"options": {**options, **dict(METHODS[method].options), **changed}}
        path.write_text(json.dumps(record))


def _seed_root(repo: Path, name: str, seed: int, values: dict[str, list[float]]) -> None:
    """A matrix ``docs/results/<name>`` of one seed: ``values`` per method, one per fold."""
    records = repo / "docs" / "results" / name
    records.mkdir(parents=True)
    spec = {"methods": list(values), "seeds": [seed], "folds": 2}
    (records / "matrix.json").write_text(json.dumps(spec))
    cv = {"rmse_1s": 3.0, "rmse_avg": 3.0, "ade": 3.0, "fde": 3.0}
    for method, by_fold in values.items():
        for fold, value in enumerate(by_fold):
            model = {"rmse_1s": value, "rmse_avg": value, "ade": value, "fde": value}
            _cell(records / method / f"seed{seed}" / f"fold{fold}", model, cv, "c0ffee")
    _fingerprint(records)


def test_claims_pool_matrices_of_other_seeds_and_pair_fold_by_seed(tmp_path: Path) -> None:
    repo = _kfold_repo(tmp_path)  # seed 0: G 1.0 / 2.0, D 1.2 / 2.5
    _fingerprint(repo / "docs" / "results" / "toy")
    _seed_root(repo, "seed1", 1, {"G": [1.1, 2.1], "D": [1.3, 2.0]})
    spec = {
        "records": "docs/results/toy", "reference": "G",
        "paper": {"horizons_s": [1], "rmse": {"G": [1.0], "D": [1.1]}},
        "claims": [{"method": "D", "claim": "worse"}],
    }  # fmt: skip
    (repo / "docs" / "results" / "claims.json").write_text(json.dumps(spec))
    one, pooled = (
        _rendered(repo, "docs/ablation.md", f"claims docs/results/claims.json records={folders}")
        for folders in ("docs/results/toy", "docs/results/toy,docs/results/seed1")
    )
    assert "| 2/2 | 0.258 | fold × seed | cannot be told |" in one
    # four (fold, seed) pairs, 3 worse: D 7.0 against G 6.2 over them
    assert "| Method D | worse | +10.0 % | +10.0 % | +12.9 % | +12.9 % |" in pooled
    assert "| 3/4 | 0.201 | fold × seed | cannot be told |" in pooled
    assert "Records: `docs/results/toy`, 4 of 4 cells" in pooled
    assert "; `docs/results/seed1`, 4 of 4 cells finished" in pooled


def test_the_brief_claims_table_keeps_the_changes_and_the_verdicts(tmp_path: Path) -> None:
    repo = _kfold_repo(tmp_path)
    spec = {
        "records": "docs/results/toy", "reference": "G",
        "paper": {"horizons_s": [1, 5], "rmse": {"G": [1.0, 3.0], "D": [1.1, 3.9]}},
        "claims": [{"method": "D", "claim": "worse"}],
    }  # fmt: skip
    (repo / "docs" / "results" / "claims.json").write_text(json.dumps(spec))
    text = _rendered(repo, "README.md", "claims docs/results/claims.json brief=true")
    assert (
        "| Method | the paper's claim | paper: Δ of the mean | here: Δ AVG | worse pairs | pairs "
        "| verdict |\n|---|---|---:|---:|---:|---|---|\n| Method D | worse | +25.0 % | +23.3 % | "
        "2/2 | fold × seed | cannot be told |"
    ) in text
    (repo / "README.md").write_text(
        "<!-- table claims docs/results/claims.json brief=yes -->\n<!-- /table -->\n"
    )
    with pytest.raises(ConfigError, match="brief=yes, expected true or false"):
        published.refresh(repo)


D_CLAIM = {
    "reference": "G", "paper": {"horizons_s": [1], "rmse": {"G": [1.0], "D": [1.1]}},
    "claims": [{"method": "D", "claim": "worse"}],
}  # fmt: skip


def _pool(results: Path) -> list:
    """The finished cells of the toy matrix and of its seed-1 continuation, pooled."""
    roots = [results / n for n in ("toy", "seed1")]
    return pooled_cells([(r, finished_cells(r, matrix_cells(r))) for r in roots])


def test_claims_pool_other_seeds_of_the_reference_on_the_common_seed(tmp_path: Path) -> None:
    repo = _kfold_repo(tmp_path)  # seed 0: G 1.0 / 2.0, D 1.2 / 2.5
    results = repo / "docs" / "results"
    _fingerprint(results / "toy")
    _seed_root(repo, "seed1", 1, {"G": [1.1]})  # G's seed 1 on fold 0 only
    done, spec = _pool(results), D_CLAIM
    # on seed 0, the one both ran: D 1.2 and 2.5 against G's 1.0 and 2.0, so 3.7 / 3.0 - 1
    assert "| +23.3 % | +23.3 % | " in claims.claims_markdown(spec, done)
    assert "| fold × common seed |" in claims.claims_markdown(spec, done)
    assert all(row.count("|") == 12 for row in claims.claims_markdown(spec, done).split("\n")[:3])
    brief = claims.claims_markdown(spec, done, brief=True).split("\n")[:3]
    assert all(row.count("|") == len(claims.BRIEF) + 1 for row in brief)


def test_the_fold_note_counts_folds_not_pairs(tmp_path: Path) -> None:
    repo = _kfold_repo(tmp_path)
    results = repo / "docs" / "results"
    for method in ("G", "D"):
        shutil.rmtree(results / "toy" / method / "seed0" / "fold1")
    _fingerprint(results / "toy")
    _seed_root(repo, "seed1", 1, {"G": [1.1], "D": [1.3]})  # fold 0 only, two seeds each
    done, spec = _pool(results), D_CLAIM
    assert "| 2/2 | " in claims.claims_markdown(spec, done)
    assert "(1 of 2 folds) |" in claims.claims_markdown(spec, done)


def test_pooled_matrices_may_differ_by_their_seeds_only(tmp_path: Path) -> None:
    repo = _kfold_repo(tmp_path)
    results = repo / "docs" / "results"
    _seed_root(repo, "seed1", 1, {"G": [1.1, 2.1]})

    with pytest.raises(ConfigError, match=r"G-seed0-fold0 of .*toy records no options"):
        _pool(results)  # the toy records predate fingerprints
    _fingerprint(results / "toy")
    assert len(_pool(results)) == 6
    _fingerprint(results / "seed1", **{"model.lr": 0.0003})
    with pytest.raises(ConfigError, match=r"G-seed1-fold0 .* by model.lr: 0.001 → 0.0003: pooled"):
        _pool(results)
    _fingerprint(results / "seed1")
    _fingerprint(results / "toy", **{"model.model.cv_anchor": False})  # D and G alike
    with pytest.raises(ConfigError, match=r"by model.model.cv_anchor: False → None"):
        _pool(results)
    _fingerprint(results / "toy")
    shutil.copytree(results / "toy" / "G" / "seed0", results / "seed1" / "G" / "seed0")
    with pytest.raises(ConfigError, match=r"G-seed0-fold0 finished in both .*toy and .*seed1"):
        _pool(results)
    shutil.rmtree(results / "seed1" / "G" / "seed0")
    (results / "seed1" / "matrix.json").write_text(
        json.dumps({"methods": ["G"], "seeds": [1], "folds": 3})
    )
    with pytest.raises(ConfigError, match=r"3-fold matrix, .* of a 2-fold one"):
        _pool(results)


def test_guf_gradient_records_make_their_table_nll_first(tmp_path: Path) -> None:
    source = tmp_path / "outputs" / "grad"
    source.mkdir(parents=True)
    for objective, mean in (("MSE", 2e-4), ("NLL", -3e-4)):
        record = {
            "objective": objective, "batches": 20, "checkpoint": "best.ckpt",
            "command": f"safecast guf-gradient --mse {objective == 'MSE'}",
            "rows": [{"block": "safety GAT", "feature": "x", "sigma": 0.0975, "mean": mean,
                      "sem": 1e-4}],
            "code": {"commit": "c0ffee", "dirty": False}, "machine": {"cpu": "x86_64"},
        }  # fmt: skip
        (source / f"guf_gradient_{objective.lower()}.json").write_text(json.dumps(record))
    (source / "other.log").write_text("not a record")
    written = published.copy_records(source, tmp_path / "docs" / "results" / "grad")
    assert sorted(p.name for p in written) == ["guf_gradient_mse.json", "guf_gradient_nll.json"]
    text = _rendered(tmp_path, "README.md", "guf-gradient docs/results/grad")
    assert "| safety GAT | x | 0.0975 | -3.0e-04 (1.0e-04) | +2.0e-04 (1.0e-04) |" in text
    assert (
        "(`safecast guf-gradient --mse False`; `safecast guf-gradient --mse True`; code c0ffee"
        in text
    )
    (tmp_path / "docs" / "results" / "none").mkdir()
    (tmp_path / "README.md").write_text(
        "<!-- table guf-gradient docs/results/none -->\n<!-- /table -->\n"
    )
    with pytest.raises(ConfigError, match=r"no guf_gradient_\*.json in"):
        published.refresh(tmp_path)
    stored = tmp_path / "docs" / "results" / "grad"
    record = json.loads((stored / "guf_gradient_nll.json").read_text())
    broken = [
        ([record], r"guf_gradient_nll.json: no field 'rows'"),
        ({**record, "rows": [{**record["rows"][0], "sigma": "0.1"}]},
         r"guf_gradient_nll.json: field 'rows\[0\].sigma' is '0.1'; expected a float"),
        ({**record, "batches": None},
         r"guf_gradient_nll.json: field 'batches' is None; expected a int"),
        ({**record, "objective": "MSE"}, r"objectives \['MSE', 'MSE'\] repeat"),
    ]  # fmt: skip
    for content, message in broken:
        (stored / "guf_gradient_nll.json").write_text(json.dumps(content))
        with pytest.raises(ConfigError, match=message):
            published.render(tmp_path, "guf-gradient", "docs/results/grad", {})


def test_the_interval_excludes_no_change_exactly_when_the_test_rejects_it() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        n = int(rng.integers(2, 8))
        theirs = dict(enumerate(rng.uniform(1.0, 2.0, n)))
        ours = {k: v + rng.normal(0.05, 0.1) for k, v in theirs.items()}
        compared = Paired(ours, theirs)
        low, high = compared.interval()
        assert low < compared.delta_pct < high
        assert (low > 0 or high < 0) == (compared.p_value < 0.05)


@pytest.mark.parametrize(
    ("diffs", "paper", "expected"),
    [
        ((0.10, 0.11, 0.12, 0.10, 0.09), 10.0, "holds, at the paper's size"),
        ((0.10, 0.11, 0.12, 0.10, 0.09), 40.0, "holds, smaller than the paper's"),
        ((0.10, 0.11, 0.12, 0.10, 0.09), None, "holds"),
        ((-0.10, -0.11, -0.12, -0.10, -0.09), 10.0, "does not hold: better"),
        ((0.01, -0.01, 0.02, -0.02, 0.0), 10.0, "not at the paper's size"),
        ((0.30, -0.20, 0.40, -0.10, 0.25), 10.0, "cannot be told"),
        ((0.10,), 10.0, "cannot be told (one pair)"),
    ],
)
def test_claim_verdicts(diffs: tuple[float, ...], paper: float | None, expected: str) -> None:
    theirs = {k: 1.0 + 0.01 * k for k in range(len(diffs))}
    ours = {k: theirs[k] + d for k, d in enumerate(diffs)}
    compared = Paired(ours, theirs)
    assert claims.verdict(compared, compared.interval(), paper) == expected


def _guf(sigma_vx: float, mu: float) -> dict:
    entry = {"sigma_init": 0.1, "mu": mu, "sigma": {"vx": sigma_vx, "x": 0.08}}  # sorted by name
    return {"intention": {**entry, "sigma_per_epoch": {"x": [0.09], "vx": [sigma_vx]}}}


def test_the_guf_table_lays_out_sigma_fold_by_fold(tmp_path: Path) -> None:
    repo = _kfold_repo(tmp_path)
    records = repo / "docs" / "results" / "toy"
    for fold, (vx, mu) in enumerate([(0.06, 0.01), (0.05, -0.03)]):
        path = records / "G" / "seed0" / f"fold{fold}" / "results.json"
        record = json.loads(path.read_text())
        path.write_text(json.dumps({**record, "guf": _guf(vx, mu)}))
    text = _rendered(repo, "docs/guf.md", "guf docs/results/toy method=G")
    assert "| module | feature | σ at the start | fold 0 | fold 1 | mean | change |" in text
    assert "| intention | vx | 0.1 | 0.060 | 0.050 | 0.055 | -45 % |" in text
    assert "| intention | x | 0.1 | 0.080 | 0.080 | 0.080 | -20 % |" in text
    assert "| intention | μ | 0 | +0.010 | -0.030 | -0.010 | |" in text
    assert text.index("| intention | x |") < text.index("| intention | vx |")  # the GAT's order
    (repo / "docs" / "guf.md").write_text(
        "<!-- table guf docs/results/toy method=D -->\n<!-- /table -->\n"
    )
    with pytest.raises(ConfigError, match="no finished cell of method D recorded its GUF"):
        published.refresh(repo)


def test_the_guf_table_of_a_run(tmp_path: Path) -> None:
    run = tmp_path / "docs" / "results" / "run"
    run.mkdir(parents=True)
    (run / "run.json").write_text(json.dumps({"command": "safecast run", "guf": _guf(0.07, 0.0)}))
    text = _rendered(tmp_path, "README.md", "guf docs/results/run")
    assert "| intention | vx | 0.1 | 0.070 | 0.070 | -30 % |" in text and "`safecast run`" in text
    (run / "run.json").write_text(json.dumps({"command": "safecast run"}))
    with pytest.raises(ConfigError, match="the run recorded no GUF noise"):
        published.refresh(tmp_path)


def test_the_parameter_table_counts_the_code(tmp_path: Path) -> None:
    """Every block's count and the totals come from the network; the paper's totals from the
    JSON file, so another paper count changes the stated difference."""
    paper = {"full": 200, "small": 100}
    (tmp_path / "paper.json").write_text(json.dumps({"parameters_k": paper}))
    text = _rendered(tmp_path, "README.md", "params paper.json")
    rows = {
        cells[1].strip(): [c.strip() for c in cells[2:4]]
        for line in text.splitlines()
        if line.startswith("| ") and len(cells := line.split("|")) == 5
    }
    for column, variant in enumerate(("full", "small")):
        table = parameter_table(SafeCast(SafeCastConfig(variant=variant)))
        for block, count in table[:-1]:
            assert rows[BLOCK_LABELS[block]][column] == f"{count:,}"
        change = f"{table[-1][1] / (1000 * paper[variant]) - 1:+.1%}".replace("%", " %")
        assert rows["**total**"][column] == (
            f"**{table[-1][1]:,}** (paper {paper[variant]} K, {change.replace('-', '−')})"
        )


def test_horizon_changes_are_ratios_of_the_fold_means(tmp_path: Path) -> None:
    records = tmp_path / "toy"
    records.mkdir()
    (records / "matrix.json").write_text(
        json.dumps({"methods": ["G", "C"], "seeds": [0], "folds": 2})
    )
    rmse = {
        "G": [(1.0, 2.0), (3.0, 4.0)],
        "C": [(1.2, 2.0), (3.2, 5.0)],
    }
    for method, folds in rmse.items():
        for fold, (one, two) in enumerate(folds):
            model = {"rmse_1s": one, "rmse_2s": two, "rmse_avg": (one + two) / 2}
            _cell(records / method / "seed0" / f"fold{fold}", model, model, "c0ffee")
    done = finished_cells(records, published.matrix_cells(records))
    changes = claims.horizon_changes(done, "C", "G")
    assert list(changes) == ["1", "2"]
    assert changes["1"] == pytest.approx(100 * (4.4 / 4.0 - 1))
    assert changes["2"] == pytest.approx(100 * (7.0 / 6.0 - 1))
    assert claims.horizon_changes(done, "D", "G") == {}


def test_the_variant_table_sets_each_verdict_beside_the_other_matrix(tmp_path: Path) -> None:
    """D is worse than G on every fold with the option and level without it: its verdict changes;
    G without the option is judged against G on the folds both finished."""
    values = {
        "with": {"G": (1.0, 2.0, 3.0), "D": (1.2, 2.3, 3.4), "F": (1.0, 2.0, 3.0)},
        "without": {"G_no_anchor": (1.1, 2.2, 3.3), "D_no_anchor": (1.1, 2.3, 3.1)},
    }
    for name, methods in values.items():
        records = tmp_path / "docs" / "results" / name
        records.mkdir(parents=True)
        spec = {"methods": list(methods), "seeds": [0], "folds": 3}
        (records / "matrix.json").write_text(json.dumps(spec))
        for method, by_fold in methods.items():
            for fold, value in enumerate(by_fold):
                model = {"wsade": value, "wsfde": value}
                cell = records / method / "seed0" / f"fold{fold}"
                _cell(cell, model, {"wsade": 5.0, "wsfde": 5.0}, name)
    marker = "variant docs/results/with,docs/results/without reference=G suffix=_no_anchor"
    text = _rendered(tmp_path, "README.md", marker)
    d_row = next(line for line in text.splitlines() if line.startswith("| Method D |"))
    columns = d_row.strip("| ").split(" | ")
    assert columns[1:4] == ["0, 1, 2", "+15.0 %", "3/3"] and columns[5] == "worse"
    assert columns[6:8] == ["-1.5 %", "1/3"] and columns[9:] == ["within noise", "yes"]
    assert "| Method F |" not in text  # no F_no_anchor to set beside it
    assert "Method G, no CV anchor against Method G on fold(s) 0, 1, 2: +10.0 %" in text
    assert "(per fold +10.0 %, +10.0 %, +10.0 %), worse on 3/3" in text
    assert "`docs/results/with`, 9 of 9 cells" in text and "`docs/results/without`, 6 of 6" in text
    assert published.refresh(tmp_path, check=True) == []


def test_the_variant_of_other_seeds_is_paired_by_fold(tmp_path: Path) -> None:
    """G of seed 1 in its own matrix against G of seed 0: paired by fold, each fold's change
    listed although the two share no seed."""
    for name, seed, by_fold in (("seed0", 0, (1.0, 2.0)), ("seed1", 1, (1.1, 1.9))):
        records = tmp_path / "docs" / "results" / name
        records.mkdir(parents=True)
        spec = {"methods": ["G"], "seeds": [seed], "folds": 2}
        (records / "matrix.json").write_text(json.dumps(spec))
        for fold, value in enumerate(by_fold):
            cell = records / "G" / f"seed{seed}" / f"fold{fold}"
            _cell(cell, {"wsade": value, "wsfde": value}, {"wsade": 5.0, "wsfde": 5.0}, name)
            record = json.loads((cell / "results.json").read_text())
            record["fingerprint"] = {"options": {"seed_everything": seed, "model.lr": 0.001}}
            (cell / "results.json").write_text(json.dumps(record))
    text = _rendered(tmp_path, "README.md", "variant docs/results/seed0,docs/results/seed1")
    assert "Method G with `--seed_everything 1` against Method G on fold(s) 0, 1: +0.0 %" in text
    assert "(per fold +10.0 %, -5.0 %), worse on 1/2" in text
    # the base gains seed 1 on fold 0: each side's seeds are averaged per fold, in the list too
    _cell(tmp_path / "docs/results/seed0/G/seed1/fold0", {"wsade": 1.4, "wsfde": 1.4},
          {"wsade": 5.0, "wsfde": 5.0}, "seed0")  # fmt: skip
    published.refresh(tmp_path)
    text = (tmp_path / "README.md").read_text()
    assert "(per fold -8.3 %, -5.0 %), worse on 0/2" in text


def test_the_variant_table_names_the_option_its_command_adds(tmp_path: Path) -> None:
    """Methods named alike in both matrices: the second's column is named by the options whose
    recorded values differ between the two matrices' reference cells on one fold."""
    base = ["--config", "x.yaml", "--methods", "G,D", "--root", "a"]
    variant = ["--config", "x.yaml", "--fold_subset", "0", "--model.model.cv_anchor", "false"]
    for name, argv, d in (("a", base, (1.2, 2.3)), ("b", [*variant, "--methods", "G,D"], (1, 2))):
        records = tmp_path / "docs" / "results" / name
        records.mkdir(parents=True)
        spec = {"argv": argv, "methods": ["G", "D"], "seeds": [0], "folds": 2}
        (records / "matrix.json").write_text(json.dumps(spec))
        for method, values in (("G", (1.0, 2.0)), ("D", d)):
            for fold, value in enumerate(values):
                cell = records / method / "seed0" / f"fold{fold}"
                _cell(cell, {"wsade": value}, {"wsade": 5.0}, name)
                record = json.loads((cell / "results.json").read_text())
                options = {"data.fold": fold, "model.model.cv_anchor": name == "a"}
                record["fingerprint"] = {"options": options}
                (cell / "results.json").write_text(json.dumps(record))
    text = _rendered(tmp_path, "README.md", "variant docs/results/a,docs/results/b")
    assert "| Δ vs Method G with `--model.model.cv_anchor false` |" in text
    assert "| Method D | 0, 1 | +16.7 % | 2/2 |" in text and "| +0.0 % | 0/2 | n/a |" in text
    assert "Method G with `--model.model.cv_anchor false` against Method G" in text
    shutil.rmtree(tmp_path / "docs" / "results" / "a" / "D" / "seed0" / "fold0")
    shutil.rmtree(tmp_path / "docs" / "results" / "b" / "D" / "seed0" / "fold1")
    text = _rendered(tmp_path, "README.md", "variant docs/results/a,docs/results/b")
    assert "No method has its four cells finished on one fold yet (with G)." in text
    assert "| Method |" not in text and "against Method G on fold(s) 0, 1: +0.0 %" in text
    shutil.rmtree(tmp_path / "docs" / "results" / "b" / "D")
    (tmp_path / "docs" / "results" / "b" / "matrix.json").write_text(
        json.dumps({"argv": variant, "methods": ["G"], "seeds": [0], "folds": 2})
    )
    text = _rendered(tmp_path, "README.md", "variant docs/results/a,docs/results/b")
    assert "No method" not in text and "Paired WSADE change. Method G with `--model" in text


def _test_run(
    folder: Path, times: dict[str, float], skipped: int = 0, failed: int = 0, errors: int = 0
) -> None:
    """A test-run record: pytest's JUnit layout with one case per ``times`` entry."""
    folder.mkdir(parents=True)
    cases = "".join(
        f'<testcase classname="tests.test_toy" name="{name}" time="{t}" />'
        for name, t in times.items()
    )
    (folder / "junit.xml").write_text(
        '<?xml version="1.0" encoding="utf-8"?><testsuites><testsuite name="pytest" '
        f'errors="{errors}" failures="{failed}" skipped="{skipped}" tests="{len(times)}" '
        f'time="{sum(times.values()) + 1:.3f}">{cases}</testsuite></testsuites>'
    )
    facts = {
        "command": "pytest -q -m not slow", "date": "2026-12-24 00:00 UTC", "exit_status": 1,
        "code": {"commit": "abc123", "dirty": False},
        "machine": {"cpu": "x86_64", "cores": 2, "torch": "2.13.0+cpu"},
    }  # fmt: skip
    (folder / "tests.json").write_text(json.dumps(facts))


def test_the_pytest_table_counts_each_run_and_lists_the_slowest(tmp_path: Path) -> None:
    (tmp_path / "docs").mkdir()
    _test_run(tmp_path / "runs" / "fast", {"test_a": 0.5, "test_b": 2.25, "test_c": 0.1}, skipped=1)
    _test_run(tmp_path / "runs" / "all", {"a": 0.5, "d": 9.0, "e": 3.0, "f": 1.0}, 0, 1, 1)
    text = _rendered(tmp_path, "docs/t.md", "pytest runs/fast,runs/all slowest=2")
    assert "| fast | `pytest -q -m not slow` | 3 | 2 | 0 | 0 | 1 | 1 | 3.9 s |" in text
    assert "| all | `pytest -q -m not slow` | 4 | 2 | 1 | 1 | 0 | 1 | 14.5 s |" in text
    assert "`runs/fast` (code abc123, 2026-12-24 00:00 UTC, x86_64 with 2 cores" in text
    slowest = text.split("| s | test |")[1]
    assert "| 9.0 | test_toy::d |\n| 3.0 | test_toy::e |\n<!--" in slowest
    written = published.copy_records(tmp_path / "runs" / "fast", tmp_path / "copy")
    assert sorted(p.name for p in written) == ["junit.xml", "tests.json"]


def test_a_pipe_in_a_test_id_stays_inside_its_cell(tmp_path: Path) -> None:
    (tmp_path / "docs").mkdir()
    _test_run(tmp_path / "runs" / "fast", {"test_a[x|y]": 2.0, "test_b": 1.0})
    facts = json.loads((tmp_path / "runs" / "fast" / "tests.json").read_text())
    facts["command"] = "pytest -k 'a or b' | tee log"
    (tmp_path / "runs" / "fast" / "tests.json").write_text(json.dumps(facts))
    text = _rendered(tmp_path, "docs/t.md", "pytest runs/fast slowest=1")
    assert "| fast | `pytest -k 'a or b' \\| tee log` | 2 |" in text
    assert "| 2.0 | test_toy::test_a[x\\|y] |" in text
    row = next(line for line in text.splitlines() if line.startswith("| 2.0 |"))
    assert len(row.replace("\\|", "").split("|")) == 4  # two cells between three pipes


@pytest.mark.parametrize(
    ("breakage", "message"),
    [
        ("<testsuites><testsuite", r"runs/all/junit.xml: not a JUnit XML report"),
        ("<testsuites></testsuites>", r"runs/all/junit.xml: no <testsuite> element"),
        ('<testsuite tests="many" time="1" />', r"<testsuite tests='many'> is not a count"),
        (
            '<testsuite tests="1" failures="0" errors="0" skipped="0" />',
            r"<testsuite time=None> is not a number of seconds",
        ),
    ],
)
def test_a_broken_test_run_record_is_named(tmp_path: Path, breakage: str, message: str) -> None:
    (tmp_path / "docs").mkdir()
    _test_run(tmp_path / "runs" / "all", {"a": 0.5})
    (tmp_path / "docs" / "t.md").write_text("<!-- table pytest runs/all -->\n<!-- /table -->\n")
    (tmp_path / "runs" / "all" / "junit.xml").write_text(breakage)
    with pytest.raises(ConfigError, match=message):
        published.refresh(tmp_path, check=True)
    (tmp_path / "docs" / "t.md").write_text(
        "<!-- table pytest runs/all slowest=-1 -->\n<!-- /table -->\n"
    )
    with pytest.raises(ConfigError, match="slowest=-1 is not a count"):
        published.refresh(tmp_path, check=True)


def test_a_junit_run_writes_its_facts_beside_the_report(
    pytester: pytest.Pytester, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytester.makeconftest("from tests.conftest import pytest_sessionfinish  # noqa: F401\n")
    pytester.makepyfile("def test_one():\n    assert 1 + 1 == 2\n")
    monkeypatch.setenv("REPORTS", "out")
    args = ("-p", "no:cacheprovider", "--junitxml", "$REPORTS/junit.xml", "-m", "not slow")
    result = pytester.runpytest_inprocess(*args)
    result.assert_outcomes(passed=1)
    assert (pytester.path / "out" / "junit.xml").is_file()
    facts = json.loads((pytester.path / "out" / "tests.json").read_text())
    assert facts["command"] == "pytest -p no:cacheprovider -m 'not slow'"
    assert facts["exit_status"] == 0
    assert facts["machine"]["cores"] and "commit" in facts["code"]
    table = published.render(pytester.path, "pytest", "out", {})
    assert "| out | `pytest -p no:cacheprovider -m 'not slow'` | 1 | 1 | 0 | 0 | 0 | 0 |" in table
    assert pytester.runpytest_inprocess("-p", "no:junitxml").ret == 0


def test_an_xdist_worker_writes_no_facts(tmp_path: Path) -> None:
    """Under xdist only the controller writes ``tests.json`` (its workers share the report
    option but write no report)."""
    from types import SimpleNamespace

    from tests.conftest import pytest_sessionfinish

    params = SimpleNamespace(args=["-n", "2"], dir=tmp_path)
    config = SimpleNamespace(
        option=SimpleNamespace(xmlpath="out/junit.xml"), invocation_params=params
    )
    worker = SimpleNamespace(config=SimpleNamespace(**vars(config), workerinput={"id": "gw0"}))
    pytest_sessionfinish(worker, 0)
    assert not (tmp_path / "out").exists()
    pytest_sessionfinish(SimpleNamespace(config=config), 0)
    assert json.loads((tmp_path / "out" / "tests.json").read_text())["command"] == "pytest -n 2"


def _compare_records(root: Path) -> Path:
    """A compare matrix of SafeCast and CS-LSTM, one seed, with its ``compare.json``."""
    records = root / "docs" / "results" / "cmp"
    records.mkdir(parents=True)
    (records / "matrix.json").write_text(
        json.dumps({"methods": ["safecast", "cslstm"], "seeds": [0]})
    )
    cv = {"rmse_1s": 3.0, "rmse_avg": 3.0}
    for method, value in (("safecast", 1.0), ("cslstm", 2.0)):
        _cell(records / method / "seed0", {"rmse_1s": value, "rmse_avg": value}, cv, "c0ffee0")
    timing = {
        "batch_size": 128, "batches": 10, "warmup_calls": 3, "threads": 2,
        "models": {"safecast": {"seed": 0, "parameters": 233313, "ms_per_batch": 40.04},
                   "cslstm": {"seed": 0, "parameters": 194954, "ms_per_batch": 52.96}},
        "constant_velocity": {"parameters": 0, "ms_per_batch": 0.126},
        "machine": {"cpu": "x86_64"}, "code": {"commit": "c0ffee1", "dirty": True},
    }  # fmt: skip
    (records / "compare.json").write_text(json.dumps(timing))
    return records


def test_the_compare_table_sets_the_timing_record_beside_the_metrics(tmp_path: Path) -> None:
    records = _compare_records(tmp_path)
    text = _rendered(tmp_path, "README.md", "compare docs/results/cmp")
    assert "| SafeCast | 1.000 | 1.000 | 233,313 | 40.0 |" in text
    assert "| CS-LSTM | 2.000 | 2.000 | 194,954 | 53.0 |" in text
    assert "| Constant velocity | 3.000 | 3.000 | 0 | 0.13 |" in text
    assert "10 test batches of 128 after 3 warm-up calls" in text
    assert "Records: `docs/results/cmp`, 2 of 2 cells finished, code c0ffee0" in text
    written = published.copy_records(records, tmp_path / "copy")
    assert tmp_path / "copy" / "compare.json" in written
    assert "code c0ffee1 (uncommitted changes), x86_64 with 2 torch thread(s)" in text


@pytest.mark.parametrize(
    ("breakage", "message"),
    [
        (lambda t: t["models"].pop("cslstm"), r"no field 'models.cslstm'"),
        (lambda t: t.pop("constant_velocity"), r"no field 'constant_velocity'"),
        (lambda t: t["models"]["safecast"].update(ms_per_batch="fast"),
         r"field 'models.safecast.ms_per_batch' is 'fast'; expected a float"),
        (lambda t: t["models"]["safecast"].update(seed=1),
         r"field 'models.safecast.seed' is 1; the first finished seed of safecast is 0"),
        (lambda t: t.clear(), r"no field 'models'"),
    ],
)  # fmt: skip
def test_a_broken_timing_record_is_named(tmp_path: Path, breakage, message: str) -> None:
    records = _compare_records(tmp_path)
    timing = json.loads((records / "compare.json").read_text())
    breakage(timing)
    (records / "compare.json").write_text(json.dumps(timing))
    (tmp_path / "README.md").write_text(
        "<!-- table compare docs/results/cmp -->\n<!-- /table -->\n"
    )
    with pytest.raises(ConfigError, match=r"cmp/compare.json: " + message):
        published.refresh(tmp_path, check=True)


def test_a_timing_record_that_is_no_object_is_named(tmp_path: Path) -> None:
    records = _compare_records(tmp_path)
    (records / "compare.json").write_text("[]")
    (tmp_path / "README.md").write_text(
        "<!-- table compare docs/results/cmp -->\n<!-- /table -->\n"
    )
    with pytest.raises(ConfigError, match=r"compare.json: no field 'models'"):
        published.refresh(tmp_path, check=True)


def test_pairs_on_the_seeds_both_ran_unless_one_is_an_ensemble() -> None:
    """A method of seed 0 against G of seeds 0 and 1: paired with G's seed 0 (the same network
    re-scored pairs with itself), not with G's mean; an ensemble's one cell against its members'
    mean; folds with no common seed: each side's mean."""
    g = {0: {0: 1.0, 1: 1.4}, 1: {0: 2.0, 1: 2.4}}
    d = {0: {0: 1.1}, 1: {0: 2.2}}
    compared = paired(d, g)
    assert compared.by == "fold × common seed" and compared.ours == {0: 1.1, 1000: 2.2}
    assert compared.theirs == {0: 1.0, 1000: 2.0}
    assert paired(g, g).by == "fold × seed"
    compared = paired(d, g, average=averaged("G_ensemble2", "G"))
    assert compared.by == "fold (seeds averaged)" and compared.theirs == {0: 1.2, 1: 2.2}
    assert not averaged("D", "G")
    assert paired({0: {1: 1.1}}, {0: {0: 1.0}}).by == "fold (seeds averaged)"


def test_paper_vs_here_reads_the_records_and_names_what_is_not_run() -> None:
    from safecast.reporting.docs_tables.paper_vs_here import paper_vs_here

    table = paper_vs_here(REPO, "docs/results/paper_vs_here.json")
    assert table.loc["highD, RMSE AVG over 1–5 s (m)", "here"] == "not run here"
    assert table.loc["highD, RMSE AVG over 1–5 s (m)"].iloc[-1].startswith("needs the highD")
    apollo = table.loc["ApolloScape, WSADE (m)"]
    assert apollo["the paper"] == "1.1253" and apollo["here"].startswith("0.965 ± 0.238 (CV 1.362")
    assert table.loc["Parameters, SafeCast", "here"].startswith("233.31 K")


def test_a_pipe_in_any_markdown_cell_is_escaped() -> None:
    """A ``|`` in a cell (or a heading) would split the row: ``render.markdown`` escapes it."""
    import pandas as pd

    from safecast.reporting.render import markdown

    frame = pd.DataFrame({"a|b": ["x | y"]}, index=pd.Index(["`p | q`"], name="what"))
    head, _, row = markdown(frame, str).splitlines()
    assert head == "| what | a\\|b |" and row == "| `p \\| q` | x \\| y |"
