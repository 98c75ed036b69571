"""The test suite's own timings as records: the ``pytest`` table kind.

``make test`` and ``make test-all`` write pytest's JUnit report (``--junitxml``) as
``outputs/tests/fast/junit.xml`` and ``outputs/tests/all/junit.xml``, with ``tests.json``
beside it (written by the suite's ``conftest.py``: the command, the code version and the
machine). ``safecast tables --collect`` copies such a
folder, and ``<!-- table pytest <folder>[,<folder>...] [slowest=N] -->`` renders one row per
folder — tests passed, failed, errored and skipped, and pytest's wall time — and, with
``slowest``, the last folder's ``N`` slowest tests (list the tier with every test last). The
standard library reads the XML; the JUnit layout is pytest's (``<testsuite tests= failures=
errors= skipped= time=>`` holding ``<testcase classname= name= time=>``).
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ElementTree
from pathlib import Path
from typing import Any

from safecast.core.errors import ConfigError

REPORT = "junit.xml"
"""The JUnit report's name in a test-run folder."""
FACTS = "tests.json"
"""The command, code version and machine of the run, beside the report."""


def read_run(folder: Path) -> tuple[ElementTree.Element, dict[str, Any]]:
    """The ``<testsuite>`` element of ``folder``'s report and the run's facts."""
    path = folder / REPORT
    try:
        root = ElementTree.parse(path).getroot()
    except FileNotFoundError:
        raise ConfigError(f"record {path} is missing (run make test or make test-all)") from None
    except ElementTree.ParseError as error:
        raise ConfigError(f"record {path}: not a JUnit XML report ({error})") from None
    suite = root if root.tag == "testsuite" else root.find("testsuite")
    if suite is None:
        raise ConfigError(f"record {path}: no <testsuite> element")
    try:
        facts = json.loads((folder / FACTS).read_text())
    except FileNotFoundError:
        raise ConfigError(f"record {folder / FACTS} is missing") from None
    except json.JSONDecodeError as error:
        raise ConfigError(f"record {folder / FACTS}, line {error.lineno}: not JSON") from None
    return suite, facts


def _count(suite: ElementTree.Element, name: str, path: Path) -> int:
    try:
        return int(suite.get(name, "0"))
    except ValueError:
        raise ConfigError(f"record {path}: <testsuite {name}=> is not a count") from None


def pytest_markdown(repo: Path, source: str, slowest: int = 0) -> str:
    """The rows of the test runs in ``source`` (comma-separated folders under ``repo``), their
    records note, and the last run's ``slowest`` slowest tests."""
    names = source.split(",")
    rows, notes, suites = [], [], []
    for name in names:
        suite, facts = read_run(repo / name)
        suites.append(suite)
        path = repo / name / REPORT
        tests, failed, errors, skipped = (
            _count(suite, key, path) for key in ("tests", "failures", "errors", "skipped")
        )
        rows.append(
            f"| {Path(name).name} | `{facts.get('command', '?')}` | {tests} | "
            f"{tests - failed - errors - skipped} | {failed} | {errors} | {skipped} | "
            f"{float(suite.get('time', 'nan')):.1f} s |"
        )
        code, machine = facts.get("code") or {}, facts.get("machine") or {}
        commit = (code.get("commit") or "?") + (
            " (uncommitted changes)" if code.get("dirty") else ""
        )
        notes.append(
            f"`{name}` (code {commit}, {facts.get('date', '?')}, {machine.get('cpu', '?')} with "
            f"{machine.get('cores', '?')} cores, torch {machine.get('torch', '?')})"
        )
    lines = [
        "| run | command | tests | passed | failed | errors | skipped | pytest's wall time |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
        *rows,
        "",
        f"Records: {'; '.join(notes)}.",
    ]
    if slowest:
        cases = sorted(
            suites[-1].iter("testcase"), key=lambda c: float(c.get("time", 0)), reverse=True
        )
        lines += ["", "| s | test |", "|---:|---|"]
        lines += [
            f"| {float(c.get('time', 0)):.1f} | {c.get('classname', '?').rsplit('.', 1)[-1]}::"
            f"{c.get('name', '?')} |"
            for c in cases[:slowest]
        ]
    return "\n".join(lines) + "\n"
