"""Every test can fail: each test function asserts, expects an exception (``pytest.raises``),
or calls a helper that does (a function of its module that asserts, or an ``assert_*``/
``assert_allclose``-style checker). Exceptions are listed in ``NO_ASSERT`` with their reason."""

from __future__ import annotations

import ast
from pathlib import Path

TESTS = Path(__file__).resolve().parent
NO_ASSERT: dict[str, str] = {}
"""``module::test`` → why the test needs no assertion of its own."""


def _checks(node: ast.AST, helpers: set[str]) -> bool:
    """Whether ``node`` holds an assert, a ``pytest.raises``/``warns`` block or a checker call."""
    for inner in ast.walk(node):
        if isinstance(inner, ast.Assert):
            return True
        if isinstance(inner, ast.Call):
            func = inner.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            if name in ("raises", "warns", "fail") or name.startswith("assert") or name in helpers:
                return True
    return False


def _helpers(tree: ast.Module) -> set[str]:
    """Module-level non-test functions that check something, directly or through another."""
    functions = {
        node.name: node
        for node in tree.body
        if isinstance(node, ast.FunctionDef) and not node.name.startswith("test_")
    }
    helpers: set[str] = set()
    for _ in range(3):  # helpers calling helpers, a few levels deep
        helpers |= {name for name, node in functions.items() if _checks(node, helpers)}
    return helpers


def _imported_helpers(tree: ast.Module) -> set[str]:
    """Checking helpers imported from other test modules (``from tests.x import helper``)."""
    names: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("tests."):
            source = TESTS / f"{node.module.split('.', 1)[1]}.py"
            if source.is_file():
                known = _helpers(ast.parse(source.read_text()))
                names |= {alias.asname or alias.name for alias in node.names if alias.name in known}
    return names


def returns_early(node: ast.FunctionDef, helpers: set[str]) -> bool:
    """Whether the test ``node`` can ``return`` before any check (it then passes having checked
    nothing): a ``return`` that no check precedes on its way from the function's start
    (nested functions are not the test's own code)."""

    def walk(body: list[ast.stmt], checked: bool) -> bool:
        for statement in body:
            if isinstance(statement, ast.Return) and not checked:
                return True
            if isinstance(statement, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                continue
            blocks = [getattr(statement, name, []) for name in ("body", "orelse", "finalbody")]
            blocks += [handler.body for handler in getattr(statement, "handlers", [])]
            if any(walk(block, checked) for block in blocks if isinstance(block, list)):
                return True
            checked = checked or _checks(statement, helpers)
        return False

    return walk(node.body, False)


def unchecked_tests() -> list[str]:
    """``module::test`` of every test function that cannot fail by itself: no check, or a
    ``return`` before its last check."""
    found = []
    for path in sorted(TESTS.glob("test_*.py")):
        tree = ast.parse(path.read_text())
        helpers = _helpers(tree) | _imported_helpers(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef) and node.name.startswith("test_"):
                name = f"{path.stem}::{node.name}"
                vacuous = not _checks(node, helpers) or returns_early(node, helpers)
                if vacuous and name not in NO_ASSERT:
                    found.append(name)
    return found


def test_every_test_checks_something() -> None:
    assert unchecked_tests() == []


def test_the_check_finds_a_test_without_assertion(tmp_path: Path) -> None:
    tree = ast.parse("def test_smoke():\n    run()\n\ndef test_real():\n    assert run()\n")
    tests = [n for n in tree.body if isinstance(n, ast.FunctionDef)]
    assert [_checks(n, _helpers(tree)) for n in tests] == [False, True]


def test_the_check_finds_a_test_that_returns_before_its_assertion() -> None:
    tree = ast.parse(
        "def test_early(x):\n    if x:\n        return\n    assert x\n\n"
        "def test_late(x):\n    assert x\n    return\n"
    )
    tests = [n for n in tree.body if isinstance(n, ast.FunctionDef)]
    assert [returns_early(n, _helpers(tree)) for n in tests] == [True, False]
