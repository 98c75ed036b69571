"""The options the SafeCast command line adds to LightningCLI's, as ``name → (type, default,
help)`` tables, in a module that loads neither Lightning nor torch: the CLI adds them to its
parser, and ``safecast <command> --help`` lists them without building it."""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any, Literal

from jsonargparse import ArgumentParser

Option = tuple[Any, Any, str]
"""An option's type, default and help text."""

RUN_OPTIONS: dict[str, Option] = {
    "monitor": (str, "val/rmse_avg", "validation metric the best checkpoint is selected by "
                "(experiments/base.yaml interpolates it into its ModelCheckpoint)"),
    "monitor_mode": (Literal["min", "max"], "min", "whether the best checkpoint has the smallest "
                     "or the largest --monitor value (--monitor epoch --monitor_mode max: the "
                     "last epoch's)"),
    "untrained": (bool, False, "test/validate/predict without a checkpoint, i.e. with untrained "
                  "weights"),
    "allow_training_data": (bool, False, "test/validate: score a split although it holds "
                            "windows that the checkpoint or one of its ensemble members trained "
                            "on; fit/run: validate and test a fine-tuning although its "
                            "model.init_checkpoint trained on some of those windows"),
    "overwrite": (bool, False, "fit/run: delete the checkpoints and outputs an earlier run left "
                  "in the run's folders instead of stopping (--ckpt_path last resumes that run "
                  "instead)"),
}  # fmt: skip
"""Every command's own options beside LightningCLI's."""
RESUME_OPTION: dict[str, Option] = {
    "ckpt_path": (str | None, None, "resume the interrupted job ('last' or a checkpoint file)"),
}
"""``run``'s and the matrices' ``--ckpt_path`` (the Lightning subcommands have their own)."""


def add_options(parser: ArgumentParser, options: Mapping[str, Option]) -> None:
    """Add ``options`` to ``parser`` as ``--<name>``."""
    for name, (kind, default, text) in options.items():
        parser.add_argument(f"--{name}", type=kind, default=default, help=text)


VERBOSE = "SAFECAST_VERBOSE"
"""The environment variable ``safecast --verbose`` sets (or a user sets to 1)."""


def verbose() -> bool:
    """Whether every library's messages are wanted (``--verbose``): Lightning's own tables too."""
    return os.environ.get(VERBOSE, "") not in ("", "0")
