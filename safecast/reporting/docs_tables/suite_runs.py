"""The test suite's own timings as records: the ``pytest`` table kind.

``make test`` and ``make test-all`` write pytest's JUnit report (``--junitxml``) as
``outputs/tests/fast/junit.xml`` and ``outputs/tests/all/junit.xml``, with ``tests.json``
beside it (written by the suite's ``conftest.py``: the command, its exit status, the code
version and the machine). ``safecast tables --collect`` copies such a folder, and
``<!-- table pytest <folder>[,<folder>...] [slowest=N] -->`` renders one row per folder — tests
passed, failed, errored and skipped, pytest's exit status and wall time — and, with
``slowest``, the last folder's ``N`` slowest tests (list the tier with every test last). The
standard library reads the XML; the JUnit layout is pytest's (``<testsuite tests= failures=
errors= skipped= time=>`` holding ``<testcase classname= name= time=>``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree
from pathlib import Path
from typing import Any

import pandas as pd

from safecast.core.errors import ConfigError
from safecast.reporting import render
from safecast.reporting.records import commit_label, read_record

REPORT = "junit.xml"
"""The JUnit report's name in a test-run folder."""
FACTS = "tests.json"
"""The command, exit status, code version and machine of the run, beside the report."""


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
    return suite, read_record(folder / FACTS)


def _number(element: ElementTree.Element, name: str, path: Path, kind: type = int) -> Any:
    """The attribute ``name`` of a report element as ``kind`` (int or float); a missing or
    malformed one is a ConfigError naming the file, the element and the attribute."""
    value = element.get(name)
    try:
        return kind(value)
    except (TypeError, ValueError):
        what = "a count" if kind is int else "a number of seconds"
        raise ConfigError(
            f"record {path}: <{element.tag} {name}={value!r}> is not {what}"
        ) from None


def _test_id(case: ElementTree.Element) -> str:
    """``test_module::name`` (or ``test_module::Class::name``) of a JUnit test case, whose
    ``classname`` is the dotted module path (``tests.test_module[.Class]``)."""
    parts = case.get("classname", "?").split(".")
    start = next((i for i, part in enumerate(parts) if part.startswith("test_")), 0)
    return "::".join([*parts[start:], case.get("name", "?")])


def pytest_markdown(repo: Path, source: str, slowest: int = 0) -> str:
    """The rows of the test runs in ``source`` (comma-separated folders under ``repo``), their
    records note, and the last run's ``slowest`` slowest tests."""
    rows, notes = [], []
    for name in source.split(","):
        suite, facts = read_run(repo / name)
        path = repo / name / REPORT
        tests, failed, errors, skipped = (
            _number(suite, key, path) for key in ("tests", "failures", "errors", "skipped")
        )
        rows.append((
            Path(name).name, f"`{facts.get('command', '?')}`", tests,
            tests - failed - errors - skipped, failed, errors, skipped,
            facts.get("exit_status", "?"), f"{_number(suite, 'time', path, float):.1f} s",
        ))  # fmt: skip
        machine = facts.get("machine") or {}
        notes.append(
            f"`{name}` (code {commit_label(facts.get('code') or {})}, {facts.get('date', '?')}, "
            f"{machine.get('cpu', '?')} with {machine.get('cores', '?')} cores, torch "
            f"{machine.get('torch', '?')})"
        )
    columns = ["run", "command", "tests", "passed", "failed", "errors", "skipped",
               "exit status", "pytest's wall time"]  # fmt: skip
    runs = pd.DataFrame(rows, columns=columns).set_index("run")
    text = render.markdown(runs, str, right=columns[2:]) + f"\nRecords: {'; '.join(notes)}.\n"
    if slowest:
        timed = [(_number(c, "time", path, float), _test_id(c)) for c in suite.iter("testcase")]
        timed.sort(key=lambda item: item[0], reverse=True)
        tests = pd.DataFrame(timed[:slowest], columns=["s", "test"]).set_index("s")
        text += "\n" + render.markdown(tests.rename(index="{:.1f}".format), str, right=["s"])
    return text
