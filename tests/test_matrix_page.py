"""Matrix pages render (``safecast.reporting.matrix_page``): the committed k-fold ablation records
of ``docs/results/apolloscape_ablation_e30`` become ``ablation.csv``, ``ablation.png`` (paired
changes against G beside the paper's) and ``ablation.html``, whose tables are HTML tables and
whose links go only to cell reports that exist; in headless Chromium its first table is the
dataset's metric table and nothing overflows 1280 px."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pandas as pd
import pytest

from safecast.reporting import matrix_tables as matrix_report
from safecast.reporting.frame import cells_frame
from safecast.reporting.matrix_page import paired_changes, write_outputs
from safecast.reporting.records import Cell, finished_cells
from tests.browser import CHROMIUM, layout
from tests.tiny_config import REPO

RECORDS = REPO / "docs" / "results" / "apolloscape_ablation_e30"
METHODS = ("A", "B", "C", "D", "E", "F", "G", "noRSS")


@pytest.fixture
def ablation(tmp_path: Path) -> tuple[Path, list[Cell]]:
    root = tmp_path / "ablation"
    shutil.copytree(RECORDS, root)
    folds = json.loads((root / "matrix.json").read_text())["folds"]
    cells = [Cell(m, 0, f, folds) for m in METHODS for f in range(folds)]
    (cells[0].folder(root) / "report.html").write_text("<html><body>a cell</body></html>")
    return root, cells


def _write(root: Path, cells: list[Cell]) -> list[Path]:
    summary = matrix_report.kfold_markdown(root, cells)
    summary += matrix_report.kfold_verdicts(root, cells, "G")
    return write_outputs(root, "ablation", summary, finished_cells(root, cells), cells, "G")


def test_a_kfold_ablation_writes_its_csv_figure_and_html_tables(ablation) -> None:
    root, cells = ablation
    written = _write(root, cells)
    assert {p.name for p in written} == {"ablation.csv", "ablation.png", "ablation.html"}
    frame = pd.read_csv(root / "ablation.csv")
    assert set(frame.method) == set(METHODS) and set(frame.fold) == set(range(5))
    assert {"wsade", "rmse_avg"} <= set(frame.metric)
    assert (root / "ablation.png").read_bytes()[:4] == b"\x89PNG"
    page = (root / "ablation.html").read_text()
    assert "<pre>" not in page and page.count("<table>") >= 2 and "| WSADE |" not in page
    links = re.findall(r'href="([^"]+)"', page)
    assert links == ["A/seed0/fold0/report.html"]  # the one cell that wrote a report


def test_paired_changes_sit_beside_the_papers(ablation) -> None:
    root, cells = ablation
    changes = paired_changes(cells_frame(finished_cells(root, cells)), "G").set_index("method")
    c = changes.loc["Method C"]
    assert c.low < c.change < c.high and c.pairs == 5 and c.change > 10  # C: +13 % on 5/5
    assert changes.loc["Method D"].paper == pytest.approx(100 * (5.84 / 4.71 - 1))
    assert pd.isna(changes.loc["SafeCast (−RSS)"].paper)  # the paper tables no number


def test_folds_still_pending_are_named_not_shown_as_no_spread(ablation) -> None:
    root, cells = ablation
    for fold in range(1, 5):  # as after --fold_subset 0: one of five folds finished
        shutil.rmtree(Cell("G", 0, fold, 5).folder(root))
    table = matrix_report.kfold_markdown(root, cells)
    label = matrix_report.METHODS["G"].label
    row = next(line for line in table.splitlines() if line.startswith(f"| {label} |"))
    assert "±" not in row and row.endswith("| 1 of 5 |")
    assert "pending" in table and "| 5 |" in table  # the other methods finished all five


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium/Chrome on this machine")
def test_the_ablation_page_renders_in_headless_chromium(ablation, tmp_path: Path) -> None:
    root, cells = ablation
    _write(root, cells)
    seen = layout(root / "ablation.html", tmp_path)
    assert seen["headings"][:3] == ["Model", "WSADE", "WSFDE"]
    assert seen["scrollWidth"] <= 1280 and seen["images"] == 1
