"""The run report reads in the order a person needs it: what the run was, the paper-layout
horizon table, safety and calibration with readable names, then the raw metrics folded away."""

from __future__ import annotations

import re
from pathlib import Path

from safecast.reporting.html import write_report_page

RESULTS = {
    "model": {
        **{f"rmse_{h}s": 0.1 * h for h in range(1, 6)}, "rmse_avg": 0.3, "rss_violation": 0.5,
        **{f"extra_metric_{k}": float(k) for k in range(30)},
    },
    "constant_velocity": {**{f"rmse_{h}s": 0.2 * h for h in range(1, 6)}, "rmse_avg": 0.6},
}  # fmt: skip


def test_report_opens_with_the_run_and_the_horizon_table(tmp_path: Path) -> None:
    facts = {"command": "safecast run --config x.yaml", "code": "abc123", "wall time": "5 s"}
    page = write_report_page(tmp_path / "report.html", "run", RESULTS, facts, "seed: 0").read_text()
    assert page.index("safecast run --config x.yaml") < page.index("<table")
    tables = re.findall(r"<table>(.*?)</table>", page)
    first = re.findall(r"<th[^>]*>(.*?)</th>", tables[0])
    assert first == ["Model", "1 s", "2 s", "3 s", "4 s", "5 s", "AVG"]
    assert "RSS violations, forecast" in tables[2] and "50.0" in tables[2]
    folded = page[page.index("<details>") :]
    assert "extra_metric_29" in folded and "extra_metric_29" not in page[: page.index("<details>")]
    assert page.count('<div class="wide"><table>') == len(tables)  # wide tables scroll in a box
