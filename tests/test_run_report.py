"""``safecast run`` end to end on a tiny config: results, the best.ckpt link and a
self-contained report.html (checked in headless Chromium when the system has it)."""

from __future__ import annotations

import csv
import json
import re
import subprocess
from pathlib import Path

import pytest

from safecast.cli import main
from tests.browser import CHROMIUM, layout
from tests.tiny_config import write_tiny_config

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def run_root(tmp_path_factory, sumo_cache) -> Path:
    root = tmp_path_factory.mktemp("run")
    config = write_tiny_config(root, sumo_cache)
    # the evaluation options the report must follow, as apolloscape.yaml sets them
    evaluation = [
        "--model.evaluation.point_forecast",
        "mixture_mean",
        "--model.evaluation.test_time_mirror",
        "true",
    ]
    guf_log = ["--trainer.callbacks+=safecast.training.callbacks.GUFNoiseLog"]
    limited = ["--trainer.limit_test_batches", "2"]  # the curve follows the table's batches
    main(["run", "--config", str(config), *evaluation, *guf_log, *limited])
    return root / "out"


def test_run_writes_results_best_link_and_report(run_root: Path) -> None:
    assert (run_root / "results.md").read_text().count("|") > 10
    assert (run_root / "best.ckpt").is_symlink() and (run_root / "best.ckpt").resolve().is_file()
    page = (run_root / "report.html").read_text()
    images = re.findall(r'<img alt="([^"]+)" src="data:image/png;base64,([^"]+)"', page)
    drawn = {"learning curves", "multimodal_0", "rmse_horizon", "guf_noise", "guf_history"}
    assert {name for name, _ in images} >= drawn
    assert all(len(data) > 1000 for _, data in images)
    assert "Constant velocity" in page and "SafeCast" in page
    assert "http://" not in page and "https://" not in page and "<script" not in page
    facts = json.loads((run_root / "run.json").read_text())
    assert facts["command"].startswith("safecast run --config")
    assert facts["code"]["version"] and facts["machine"]["cores"] >= 1
    vx = facts["guf"]["intention"]["sigma_per_epoch"]["vx"]  # 1 epoch logged by GUFNoiseLog
    assert len(vx) == 1 and 0 < facts["guf"]["intention"]["sigma"]["vx"] < 1
    assert float(facts["wall time"].split()[0]) > 0
    assert facts["options"]["model.evaluation.point_forecast"] == "mixture_mean"  # resolved
    assert page.index(facts["command"]) < page.index("<table")


def test_report_curve_is_the_results_table(run_root: Path) -> None:
    """The RMSE-vs-horizon figure plots the forecast the table scores: at the table's horizons
    its numbers (``figures/rmse_horizon.csv``) are the table's, model and constant velocity."""
    results = json.loads((run_root / "results.json").read_text())
    rows = list(csv.DictReader((run_root / "figures" / "rmse_horizon.csv").open()))
    by_time = {round(float(r["horizon_s"]), 6): r for r in rows}
    horizons = [k for k in results["model"] if k.startswith("rmse_") and k.endswith("s")]
    assert horizons
    for key in horizons:
        row = by_time[round(float(key[5:-1]), 6)]
        assert float(row["model_rmse"]) == pytest.approx(results["model"][key], rel=1e-5)
        cv = results["constant_velocity"][key]
        assert float(row["cv_rmse"]) == pytest.approx(cv, rel=1e-5)


@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium/Chrome on this machine")
def test_report_renders_in_headless_chromium(run_root: Path, tmp_path: Path) -> None:
    page = run_root / "report.html"
    shot = tmp_path / "shot.png"
    done = subprocess.run(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--enable-logging=stderr",
         "--v=0", f"--screenshot={shot}", "--window-size=1200,3000", page.as_uri()],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    assert shot.stat().st_size > 20000  # the images were drawn, not a blank page
    assert "Uncaught" not in done.stderr and "CONSOLE(" not in done.stderr
    dom = subprocess.run(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--dump-dom", page.as_uri()],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert dom.stdout.count("<img") >= 3
    seen = layout(page, tmp_path)
    assert seen["headings"] == ["Model", "1 s", "2 s", "3 s", "4 s", "5 s", "AVG"]
    assert seen["scrollWidth"] <= 1280  # nothing overflows the window
