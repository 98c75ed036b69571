"""Every ``safecast`` command shown in the shell blocks of the README, the docs and the model
cards still parses:
the LightningCLI-based ones with ``--print_config`` (nothing is built or run), the others with
``--help``, each of whose options must be one the command offers."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from safecast.cli import main

REPO = Path(__file__).resolve().parents[1]
DOCS = [
    REPO / "README.md",
    *sorted((REPO / "docs").rglob("*.md")),
    *sorted((REPO / "checkpoints").glob("*/README.md")),
]
PRINT_CONFIG = {
    *("fit", "validate", "test", "predict", "run", "data-stats", "plot-sample", "figures"),
    "guf-gradient",
    *("ablation", "compare", "kfold"),
}
"""Commands whose parser is LightningCLI's: ``--print_config`` parses every option and stops."""


def shell_commands(path: Path) -> list[str]:
    """The ``safecast …`` lines of ``path``'s bash blocks, continuations joined, comments cut."""
    found = []
    for block in re.findall(r"```bash\n(.*?)```", path.read_text(), flags=re.S):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split(" #")[0].strip().removeprefix(".venv/bin/")
            if line.startswith("safecast ") and "<" not in line:
                found.extend(part.strip() for part in line.split(";"))
    return found


COMMANDS = sorted({(p.relative_to(REPO).as_posix(), c) for p in DOCS for c in shell_commands(p)})


def test_the_docs_show_commands() -> None:
    assert len(COMMANDS) >= 15
    assert {c.split()[1] for _, c in COMMANDS} >= {"fit", "test", "run", "kfold", "export"}


def _cases() -> list:
    """Every documented command; in the fast tier the first of each subcommand, the others
    in the slow one (each parse builds a LightningCLI parser: about a second)."""
    seen: set[str] = set()
    cases = []
    for doc, command in COMMANDS:
        first = command.split()[1] not in seen
        seen.add(command.split()[1])
        marks = () if first else (pytest.mark.slow,)
        cases.append(pytest.param(doc, command, marks=marks, id=command))
    return cases


@pytest.mark.parametrize(("doc", "command"), _cases())
def test_documented_command_parses(doc: str, command: str, capsys, monkeypatch) -> None:
    monkeypatch.chdir(REPO)
    argv = shlex.split(command)[1:]
    if argv == ["--version"]:
        main(argv)
        assert capsys.readouterr().out.startswith("safecast ")
        return
    check = "--print_config" if argv[0] in PRINT_CONFIG else "--help"
    try:
        main([*argv, check])
        code = 0
    except SystemExit as stop:
        code = stop.code
    out = capsys.readouterr().out
    assert code in (0, None), f"{doc}: {command}\n{out[-2000:]}"
    if check == "--help":
        offered = set(re.findall(r"--[\w.]+", out))
        typed = {a.split("=")[0] for a in argv if a.startswith("--")}
        assert typed <= offered | {"--config"}, f"{doc}: {command}: {typed - offered}"
