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


def unchecked_tests() -> list[str]:
    """``module::test`` of every test function that cannot fail by itself."""
    found = []
    for path in sorted(TESTS.glob("test_*.py")):
        tree = ast.parse(path.read_text())
        helpers = _helpers(tree) | _imported_helpers(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef) and node.name.startswith("test_"):
                name = f"{path.stem}::{node.name}"
                if not _checks(node, helpers) and name not in NO_ASSERT:
                    found.append(name)
    return found


def test_every_test_checks_something() -> None:
    assert unchecked_tests() == []


def test_the_check_finds_a_test_without_assertion(tmp_path: Path) -> None:
    tree = ast.parse("def test_smoke():\n    run()\n\ndef test_real():\n    assert run()\n")
    tests = [n for n in tree.body if isinstance(n, ast.FunctionDef)]
    assert [_checks(n, _helpers(tree)) for n in tests] == [False, True]
