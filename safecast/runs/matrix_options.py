"""The matrix commands' own options (``ablation``, ``compare``, ``kfold``) and their comma-separated
types, in a module that loads neither Lightning nor torch (``--help`` lists them at once)."""

from __future__ import annotations

from typing import Any, Literal

from jsonargparse.typing import NonNegativeInt, PositiveInt, register_type

from safecast.training.options import Option


class CommaInts(tuple):
    """Comma-separated integers >= 0 on the command line (``--seeds 0,1,2``)."""


class CommaNames(tuple):
    """Comma-separated names on the command line (``--methods A,D,G``)."""


def _comma_text(value: Any) -> str:
    """The command line's ``a,b,c`` (or a YAML list, from a config file) as one string."""
    return ",".join(map(str, value)) if isinstance(value, list | tuple) else str(value)


def _comma_ints(value: Any) -> CommaInts:
    text = _comma_text(value)
    try:
        values = [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        values = []
    if not values or min(values) < 0:
        raise ValueError(f"{text!r}: expected comma-separated integers >= 0, e.g. 0,1,2")
    return CommaInts(values)


def _comma_names(value: Any) -> CommaNames:
    return CommaNames(t.strip() for t in _comma_text(value).split(",") if t.strip())


register_type(CommaInts, serializer=lambda v: ",".join(map(str, v)), deserializer=_comma_ints)
register_type(CommaNames, serializer=",".join, deserializer=_comma_names)

MATRIX_OPTIONS: dict[str, Option] = {
    "methods": (CommaNames | None, None, "comma-separated method keys (default per command)"),
    "seeds": (CommaInts | None, None, "comma-separated seeds (default 0,1,2 for ablation, 0 for "
              "compare and kfold)"),
    "root": (str | None, None, "matrix folder (default <trainer.default_root_dir>/<command>)"),
    "launcher": (Literal["inline", "submitit"], "inline", "how cells run"),
    "cluster": (str | None, None, "submitit cluster: local, slurm or debug (default: SLURM when "
                "available)"),
    "timeout_min": (PositiveInt, 24 * 60, "submitit job time limit in minutes"),
    "slurm_partition": (str | None, None, "SLURM partition"),
    "gpus_per_node": (NonNegativeInt, 0, "GPUs per SLURM job (one DDP rank per GPU)"),
    "folds": (int | None, None, "the number of folds of a k-fold by recording (>= 2; kfold: "
              "default 5; ablation: none unless given)"),
    "fold_subset": (CommaInts | None, None, "k-fold: run only these folds now (e.g. 0,1; the "
                    "others stay pending for a later run or another machine)"),
    "rescore_from": (str | None, None, "another matrix folder: test its cells' selected "
                     "checkpoints with these options instead of training"),
    "rerun": (bool, False, "run again the cells whose recorded options differ from these "
              "(false: such cells stop the matrix before anything runs)"),
}  # fmt: skip
"""The matrix commands' own options (``ablation``, ``compare``, ``kfold``): type, default, help."""
