"""``safecast ablation``, ``compare`` and ``kfold``: the matrix command's options, its cells
(``runs.matrix``) and its report."""

from __future__ import annotations

import json
from pathlib import Path

from safecast.core.console import console
from safecast.core.errors import ConfigError
from safecast.core.io import atomic_write_text
from safecast.runs.matrix_options import MATRIX_OPTIONS
from safecast.training.cli import parsed_config


def run_matrix_command(argv: list[str], kind: str) -> None:
    """``safecast ablation|compare|kfold``: the matrix of ``kind`` over ``argv``, its report."""
    from safecast.reporting import matrix_tables as matrix_report
    from safecast.reporting import records
    from safecast.runs import matrix

    config = parsed_config(argv, MATRIX_OPTIONS, prog=f"safecast {kind}")
    defaults = matrix.KINDS[kind]
    methods = records.check_methods(config.methods or defaults.methods)
    seeds = list(config.seeds or defaults.seeds)
    folds = config.folds if config.folds is not None or kind != "kfold" else 5
    if folds is not None and (kind == "compare" or folds < 2):
        raise ConfigError(f"--folds {folds}: expected an integer >= 2, for kfold or ablation")
    root = Path(config.root or Path(config.trainer.default_root_dir or ".") / kind)
    if root.exists() and not root.is_dir():
        raise ConfigError(f"--root {root} is a file; expected a matrix folder")
    launcher = matrix.Launcher(
        kind=config.launcher, cluster=config.cluster, timeout_min=config.timeout_min,
        slurm_partition=config.slurm_partition, gpus_per_node=config.gpus_per_node,
    )  # fmt: skip
    rest = list(argv)
    if folds is not None:
        matrix.check_folds(rest, folds)
    group = f"{kind}-{root.name}"
    cells = matrix.run_matrix(
        kind, rest, root, methods, seeds, launcher, group, folds, config.rescore_from, config.rerun,
        config.fold_subset,
    )  # fmt: skip
    subset = config.fold_subset
    ran = [c for c in cells if subset is None or c.fold in subset]
    failed = matrix.failed_cells(root, ran)
    if len(failed) == len(ran):
        for line in failed:
            console.print(line, highlight=False, soft_wrap=True)
        raise ConfigError(f"every cell of {root} failed (each cell's error.txt has the trace)")
    reference = defaults.reference
    done = records.finished_cells(root, cells)
    drawn = None
    if kind == "ablation" and folds is None:
        path = matrix_report.write_summary(root, cells, reference, "ablation")
        drawn = path.with_suffix(".png")
    elif folds is not None:
        path = root / f"{kind}.md"
        verdicts = matrix_report.kfold_verdicts(root, cells, reference) if kind != "kfold" else ""
        path.write_text(matrix_report.kfold_markdown(root, cells) + verdicts)
    else:
        from safecast.reporting.compare_table import TIMINGS, compare_markdown
        from safecast.runs.compare import timings

        atomic_write_text(root / TIMINGS, json.dumps(timings(rest, root, done), indent=2))
        path = root / "compare.md"
        notes = matrix_report.code_note([r for _, r in done])
        path.write_text(compare_markdown(root, cells) + "\n" + notes)
    from safecast.reporting.matrix_page import write_outputs

    summary = path.read_text()
    written = write_outputs(root, kind, summary, done, cells, reference, drawn)
    console.print(summary)
    console.print(f"written: {', '.join(map(str, [path, *written]))} (and the cells under {root})")
    if failed:
        for line in failed:
            console.print(line, highlight=False, soft_wrap=True)
        console.print(f"[bold red]{len(failed)} of {len(ran)} cells failed[/bold red]: rerun "
                      "the command to retry them")  # fmt: skip
        raise SystemExit(1)
