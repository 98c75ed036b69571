"""What a refused command says: the CLI's one-line errors (exit status 2), for the CLI guard
tests (``tests/test_cli_guards_*.py``)."""

from __future__ import annotations

import pytest

from safecast.cli import main


def error_text(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """The output of a command that stops with status 2, its whitespace runs made one space."""
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    captured = capsys.readouterr()
    return " ".join((captured.out + captured.err).split())


def error_lines(argv: list[str], capsys: pytest.CaptureFixture[str]) -> list[str]:
    """The non-empty output lines of a command that stops with status 2."""
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    captured = capsys.readouterr()
    return [line.strip() for line in (captured.out + captured.err).splitlines() if line.strip()]
