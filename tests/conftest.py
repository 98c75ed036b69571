"""Shared fixtures and the two test tiers.

``make test`` runs everything not marked ``slow`` (the marker is registered in pyproject:
tests that train beyond a few steps, start a subprocess, simulate SUMO, export ONNX or open a
browser); ``make test-all`` runs both tiers with the thorough Hypothesis profile. Both write
pytest's JUnit report, and :func:`pytest_sessionfinish` the run's facts beside it, as the
record the ``pytest`` tables of ``docs/testing.md`` are made from.
"""

from __future__ import annotations

import json
import os
import shlex
import time
from pathlib import Path

import pytest
import torch
from hypothesis import settings

pytest_plugins = ["pytester"]

settings.register_profile("fast", max_examples=25)
settings.register_profile("thorough", max_examples=100)
settings.load_profile("fast")


@pytest.fixture
def one_thread():
    """Tiny tensors gain nothing from intra-op threads, and lose a lot on a busy machine."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="session")
def sumo_cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One cache folder for every tiny SUMO config of a pytest run: the 60 s recording is
    simulated once and read from the cache by every later test (cache entries are keyed by
    their settings, so tests with other settings still get their own)."""
    return tmp_path_factory.mktemp("sumo-cache")


def _untracked(repo: Path) -> set[str] | None:
    """Files in the checkout that git neither tracks nor ignores (None outside a git checkout)."""
    import subprocess

    done = subprocess.run(
        ["git", "-C", str(repo), "ls-files", "--others", "--exclude-standard"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    return set(done.stdout.split()) if done.returncode == 0 else None


@pytest.fixture(scope="session", autouse=True)
def leaves_the_checkout_clean():
    """No test writes into the repository (a run with no output folder once left its
    config.yaml at the root): files that appear untracked during the session fail it."""
    repo = Path(__file__).resolve().parents[1]
    before = _untracked(repo)
    yield
    after = _untracked(repo)
    if before is not None and after is not None:
        assert after <= before, f"tests wrote into the checkout: {sorted(after - before)}"


def _without_report_option(args: list[str]) -> list[str]:
    """pytest's arguments less ``--junitxml``/``--junit-xml`` and its path (either spelling,
    ``=PATH`` or the next argument)."""
    kept, skip = [], False
    for arg in args:
        if skip:
            skip = False
        elif arg in ("--junitxml", "--junit-xml"):
            skip = True
        elif not arg.startswith(("--junitxml=", "--junit-xml=")):
            kept.append(arg)
    return kept


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """With ``--junitxml``, write ``tests.json`` beside the report: the command, its exit
    status, the code version and the machine (``safecast.reporting.docs_tables.suite_runs``). The
    controller only, under xdist (whose workers write no report)."""
    report = getattr(session.config.option, "xmlpath", None)  # None under -p no:junitxml
    if not report or hasattr(session.config, "workerinput"):
        return
    from safecast.reporting.docs_tables.suite_runs import FACTS
    from safecast.training.fingerprint import code_version, machine

    params = session.config.invocation_params
    facts = {
        "command": shlex.join(["pytest", *_without_report_option(list(params.args))]),
        "exit_status": int(exitstatus),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "code": code_version(),
        "machine": machine(),
    }
    # the path as pytest's junitxml plugin resolves it
    folder = (params.dir / Path(os.path.expandvars(report)).expanduser()).parent
    folder.mkdir(parents=True, exist_ok=True)
    (folder / FACTS).write_text(json.dumps(facts, indent=1) + "\n")
