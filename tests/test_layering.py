"""The package's layering: every role folder of ``safecast`` imports only from its own and the
lower ones, so the import graph between the folders has no cycle. Module-level and
function-level imports both count."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "safecast"
LAYERS = (
    "core",  # errors, file checks, batch contract, Forecast, Gaussians, blocking, mirroring
    "sim",  # the SUMO default
    "data",  # formats (reader + DataModule per dataset) and the sample pipeline
    "safety",  # RSS distances and parameters, violations, collisions
    "nn",  # the paper's blocks
    "models",  # SafeCast, SafeCast-small, CS-LSTM, constant velocity
    "evaluation",  # metrics, the challenge scorer
    "training",  # LightningModule, losses, callbacks, fingerprints, writer, Lightning CLI
    "reporting",  # tables, figures, HTML report, matrix tables and records
    "runs",  # the main job, matrices, export
    "cli",  # the command line
)
"""Role folders from the bottom up: each may import its own and the ones before it."""


def role(module: str) -> str | None:
    """The role folder of a ``safecast.…`` module name (None for the package root)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def imports(path: Path) -> set[str]:
    """The ``safecast.…`` modules ``path`` imports."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "safecast":
                found |= {f"safecast.{a.name}" for a in node.names}
            elif node.module.startswith("safecast."):
                found.add(node.module)
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("safecast.")}
    return found


def violations(package: Path = PACKAGE) -> list[str]:
    """``module -> imported`` for every import that goes up the layers (or into no layer)."""
    bad = []
    for path in sorted(package.rglob("*.py")):
        module = ".".join(path.relative_to(package.parent).with_suffix("").parts)
        own = role(module)
        if own is None:
            continue
        for target in sorted(imports(path)):
            other = role(target)
            if other is None or other == own:
                continue
            if other not in LAYERS or own not in LAYERS or LAYERS.index(other) > LAYERS.index(own):
                bad.append(f"{module} -> {target}")
    return bad


def test_the_top_level_holds_only_role_folders() -> None:
    modules = {p.stem for p in PACKAGE.glob("*.py")} - {"__init__"}
    folders = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()}
    assert modules == set()
    assert folders == set(LAYERS)
    for folder in LAYERS:
        assert ast.get_docstring(ast.parse((PACKAGE / folder / "__init__.py").read_text()))


def test_imports_run_down_the_layers_only() -> None:
    assert violations() == []


def test_an_upward_import_is_found(tmp_path: Path) -> None:
    for folder, text in (("nn", "from safecast.models.cslstm import X\n"), ("models", "")):
        (tmp_path / "safecast" / folder).mkdir(parents=True)
        (tmp_path / "safecast" / folder / "__init__.py").write_text(text)
    assert violations(tmp_path / "safecast") == ["safecast.nn.__init__ -> safecast.models.cslstm"]
