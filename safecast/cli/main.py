"""``safecast`` command line.

``fit | validate | test | predict`` are LightningCLI subcommands over :class:`SafeCastModule`
and any :class:`TrajectoryDataModule` (``--config experiments/<name>.yaml``, command-line
overrides as ``--model.optimizer.lr 3e-4``); ``run`` is the main job (fit, test on the best
checkpoint, report; orchestrated in ``safecast.runs.experiment``); the other commands are in
``safecast.cli.commands``.

Nothing heavy is imported before a command runs: ``--version``, ``--help`` and ``<command>
--help`` answer without torch or Lightning (the commands that parse the experiment's whole
configuration print their own options and the way to the full list, ``--help full``). Output
is quiet by default: the ``safecast`` loggers' lines and every warning are shown, other
libraries' INFO lines and known-harmless warnings are not; ``--verbose`` (or
``SAFECAST_VERBOSE=1``) shows them all, ``--debug`` (or ``SAFECAST_DEBUG=1``) also the traceback
of a user error.
"""

from __future__ import annotations

import atexit
import difflib
import logging
import os
import re
import signal
import sys
import warnings
from argparse import ArgumentError
from collections.abc import Iterator
from itertools import pairwise
from pathlib import Path
from typing import Any

from rich.logging import RichHandler
from rich.markup import escape
from rich.table import Table

import safecast
from safecast.cli.commands import COMMANDS, MATRICES, OWN_HELP, TOOL_ARGUMENTS, parser
from safecast.core.console import console
from safecast.core.errors import ConfigError, DataFormatError, TrainingError
from safecast.training.options import VERBOSE, verbose

LIGHTNING_COMMANDS = {
    "fit": "train a model (--config experiments/<name>.yaml; --ckpt_path last resumes)",
    "validate": "score a checkpoint on the validation split",
    "test": "score a checkpoint on the test split, constant velocity beside it",
    "predict": "write a checkpoint's forecasts (PredictionWriter callback)",
}
USER_ERRORS = (ConfigError, DataFormatError, TrainingError, FileNotFoundError)
"""Errors caused by the input or the settings (with Lightning's ``MisconfigurationException``
once Lightning is loaded): printed as one line (``--debug`` shows the traceback), as is torch's
error loading a checkpoint's weights into a network of other shapes (:func:`network_mismatch`).
Any other exception is a bug and keeps its traceback."""
QUIET_WARNINGS = (
    r".*isinstance\(treespec, LeafSpec\)",
    r".*The number of training batches .* is smaller than the logging interval",
    r".*Checkpoint directory .* exists and is not empty",
    r".*LightningCLI's args parameter",
    r".*does not have many workers which may be a bottleneck",
    r".*Be aware that when using `ckpt_path`.* callbacks: \['(RunFingerprint|InterruptReport)'"
    r"(, '(RunFingerprint|InterruptReport)')?\]",
    r".*dirpath has changed from",
)
"""Warnings of other libraries that say nothing a user can act on (``--verbose`` shows them)."""
LIGHT = ("simulate", "evaluate-apolloscape", "tables", "params")
"""Commands that run without Lightning."""
SIGTERM_STATUS = 128 + int(signal.SIGTERM)
"""Exit status of a command stopped by SIGTERM (143, as the shell reports a killed process)."""
SIGINT_STATUS = 128 + int(signal.SIGINT)
"""Exit status of a command stopped by Ctrl-C (130, as the shell reports it)."""


def main(argv: list[str] | None = None) -> None:
    """Entry point: runs the command; a user error or a bad option prints one line (a bad
    option a second one: where the options are listed) and exits with status 2, a SIGTERM
    stops it with status 143 and Ctrl-C with 130 (after ``fit`` said what it lost), wherever
    in the command it lands (importing, parsing, running, printing an error)."""
    try:
        run_command(list(sys.argv[1:] if argv is None else argv))
    except KeyboardInterrupt:
        stopped_by_ctrl_c()


def run_command(argv: list[str]) -> None:
    """:func:`main` but for Ctrl-C outside Lightning's loops: the command, its user errors as
    one line with status 2, a SIGTERM with status 143."""
    debug = _flag(argv, "--debug", "SAFECAST_DEBUG")
    if "--verbose" in argv:
        os.environ[VERBOSE] = "1"
    argv = [a for a in argv if a not in ("--debug", "--verbose")]
    try:
        quiet_output(not verbose())
        dispatch(argv)
    except SystemExit as stop:
        if _is_sigterm(stop):
            console.print("[bold red]stopped by SIGTERM[/bold red]", highlight=False)
            raise SystemExit(SIGTERM_STATUS) from None
        # Lightning's fit turns Ctrl-C into sys.exit(1), the status of a failed command
        if isinstance(stop.__context__, KeyboardInterrupt):
            stopped_by_ctrl_c()
        raise
    except Exception as error:
        if debug:
            raise
        parsing = user_error(error, (ArgumentError,))
        if parsing is not None:
            say_error(" ".join(str(parsing).split()))
            console.print(f"{help_command(argv)} lists the options", highlight=False)
            raise SystemExit(2) from None
        line = error_line(error, argv)
        if line is None:
            raise
        say_error(line)
        raise SystemExit(2) from None


def module_main() -> None:
    """``python -m safecast.cli``: :func:`main`, leaving the interpreter with status 130 after
    a Ctrl-C through ``os._exit`` once the exit handlers ran. Run as a module, CPython exits by
    SIGINT itself (status -2, as if nothing had caught it) after any Ctrl-C that landed in
    ``exec``'d code, such as a dataclass being built while a library is imported, even one
    caught and answered; the ``safecast`` script exits 130 as it is."""
    try:
        main()
    except SystemExit as stop:
        if stop.code != SIGINT_STATUS:
            raise
        atexit._run_exitfuncs()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(SIGINT_STATUS)


def _flag(argv: list[str], option: str, variable: str) -> bool:
    """Whether ``option`` is on the command line or ``variable`` is set (not to 0)."""
    return option in argv or os.environ.get(variable, "") not in ("", "0")


def _is_sigterm(stop: SystemExit) -> bool:
    """Whether ``stop`` is Lightning's ``SIGTERMException`` (a SystemExit)."""
    module = sys.modules.get("lightning.pytorch.utilities.exceptions")
    return module is not None and isinstance(stop, module.SIGTERMException)


def user_errors() -> tuple[type[BaseException], ...]:
    """:data:`USER_ERRORS`, and Lightning's ``MisconfigurationException`` once it is loaded."""
    module = sys.modules.get("lightning.fabric.utilities.exceptions")
    return (*USER_ERRORS, module.MisconfigurationException) if module else USER_ERRORS


class QuietFilter(logging.Filter):
    """Passes warnings and errors, and the ``safecast`` loggers' lines (what a user reads)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return record.levelno >= logging.WARNING or record.name.split(".")[0] == "safecast"


def quiet_output(quiet: bool) -> None:
    """Log through rich on a terminal (one plain line per record when piped); ``quiet``: other
    libraries' INFO lines (Lightning's GPU and tip lines, wandb's banner) and the
    :data:`QUIET_WARNINGS` are not shown."""
    if console.is_terminal:
        handler: logging.Handler = RichHandler(console=console, show_time=False, show_path=False)
    else:
        handler = logging.StreamHandler(sys.stdout)
        handler.setFormatter(logging.Formatter("%(levelname)s %(message)s"))
    if quiet:
        handler.addFilter(QuietFilter())
        os.environ.setdefault("WANDB_SILENT", "true")
        for pattern in QUIET_WARNINGS:
            warnings.filterwarnings("ignore", pattern)
    logging.basicConfig(level=logging.INFO, format="%(message)s", handlers=[handler])


def say_error(text: str) -> None:
    """Print ``text`` as the command's error line."""
    console.print(f"[bold red]error:[/bold red] {escape(text)}", highlight=False, soft_wrap=True)


def stopped_by_ctrl_c() -> None:
    """Say that Ctrl-C stopped the command and exit with :data:`SIGINT_STATUS`."""
    console.print("[bold red]stopped by Ctrl-C (SIGINT)[/bold red]", highlight=False)
    raise SystemExit(SIGINT_STATUS) from None


def help_command(argv: list[str]) -> str:
    """The command that lists the options of the command ``argv`` runs."""
    known = argv and (argv[0] in LIGHTNING_COMMANDS or argv[0] in COMMANDS)
    return f"safecast {argv[0]} --help" if known else "safecast --help"


def causes(error: BaseException) -> Iterator[BaseException]:
    """``error`` and the errors it wraps, each once (jsonargparse re-raises errors of the classes
    it instantiates as a ``ValueError`` with the original as its cause/context)."""
    seen: set[int] = set()
    current: BaseException | None = error
    while current is not None and id(current) not in seen:
        yield current
        seen.add(id(current))
        current = current.__cause__ or current.__context__


def user_error(
    error: BaseException, kinds: tuple[type[BaseException], ...]
) -> BaseException | None:
    """``error`` or the error of one of ``kinds`` it wraps (:func:`causes`); else None."""
    return next((cause for cause in causes(error) if isinstance(cause, kinds)), None)


def error_line(error: Exception, argv: list[str]) -> str | None:
    """The one line of a user error (:func:`user_errors`) or of a checkpoint whose weights do
    not fit the network built (:func:`network_mismatch`); None for a bug."""
    cause = user_error(error, user_errors())
    if cause is not None:
        return str(cause)
    loading = [c for c in causes(error) if str(c).startswith(STATE_DICT_ERROR)]
    return network_mismatch(str(loading[0]), argv) if loading else None


STATE_DICT_ERROR = "Error(s) in loading state_dict"
"""How torch's ``RuntimeError`` of ``load_state_dict`` starts (Lightning loading a checkpoint)."""
SIZE_MISMATCH = re.compile(
    r"size mismatch for (\S+): copying a param with shape torch\.Size\((\[.*?\])\) from "
    r"checkpoint, the shape in current model is torch\.Size\((\[.*?\])\)"
)
KEY_MISMATCH = re.compile(r'(Missing|Unexpected) key\(s\) in state_dict: "([^"]+)"')


def network_mismatch(message: str, argv: list[str]) -> str:
    """The line for torch's error loading a checkpoint's state dict into the network the
    configuration builds (a hand-edited checkpoint, another network's): the checkpoint
    (``--ckpt_path``) and the first key that does not fit."""
    detail = (message.splitlines()[1:] or [""])[0].strip()
    if size := SIZE_MISMATCH.search(detail):
        key, theirs, ours = size.groups()
        detail = f"{key}: shape {theirs} in the checkpoint, {ours} in the network"
    elif keys := KEY_MISMATCH.search(detail):
        kind, key = keys.groups()
        detail = f"{key}: {'not in the checkpoint' if kind == 'Missing' else 'not in the network'}"
    given = [v for flag, v in pairwise(argv) if flag == "--ckpt_path"]
    given += [a.split("=", 1)[1] for a in argv if a.startswith("--ckpt_path=")]
    where = f"--ckpt_path {given[-1]}" if given else "the checkpoint"
    return (
        f"{where} holds another network than the configuration builds ({detail}): give a "
        "checkpoint of this network, or the settings it was trained with"
    )


def print_usage() -> None:
    """``safecast --help``: every command with its one-line purpose."""
    title = escape("usage: safecast <command> [--help] [options]   (safecast --version)")
    table = Table(title=title, show_header=False)
    for name, purpose in purposes().items():
        table.add_row(name, purpose)
    console.print(table)
    console.print(
        "--verbose shows every library's messages, --debug the traceback of an error",
        highlight=False,
    )


def purposes() -> dict[str, str]:
    """Every command and the first sentence of its docstring."""
    found = dict(LIGHTNING_COMMANDS)
    for name, command in COMMANDS.items():
        found[name] = " ".join((command.__doc__ or "").split("\n\n")[0].split())
    return found


def unknown_command(name: str) -> str:
    """The line for a command that does not exist, with the nearest one when there is one."""
    near = difflib.get_close_matches(name, list(purposes()), n=1, cutoff=0.6)
    hint = f" (did you mean {near[0]}?)" if near else ""
    return f"unknown command {name!r}{hint}; safecast --help lists them"


def quick_help(command: str) -> None:
    """``safecast <command> --help`` for a command whose parser loads Lightning or torch (one
    that parses the experiment's configuration, or ``params``): its own options and how to
    reach the rest (``--help full``), without loading either."""
    from safecast.training.options import RESUME_OPTION, RUN_OPTIONS, add_options

    purpose = purposes()[command]
    if command in OWN_HELP:
        options = parser(command, purpose)
        OWN_HELP[command](options)
        options.print_help()
        return
    full = (
        "Every option of the model, the data and the trainer (--model.*, --data.*, --trainer.*, "
        f"--seed_everything) is accepted too: `safecast {command} --help full` lists them "
        "(it loads Lightning, a few seconds), --print_config prints the resolved configuration."
    )
    options = parser(command, f"{purpose}\n\n{full}")
    options.add_argument("--config", type=str, help="a YAML config (experiments/<name>.yaml); "
                         "several are merged in order")  # fmt: skip
    add_options(options, RUN_OPTIONS)
    if command in LIGHTNING_COMMANDS:
        text = "a checkpoint file or 'last' (fit: resume; the others: what is scored)"
        options.add_argument("--ckpt_path", type=str | None, default=None, help=text)
    elif command == "run":
        add_options(options, RESUME_OPTION)
    elif command in MATRICES:
        from safecast.reporting.records import METHODS
        from safecast.runs.matrix_options import MATRIX_OPTIONS

        add_options(options, MATRIX_OPTIONS)
        methods = ", ".join(f"{key} ({method.label})" for key, method in METHODS.items())
        options.epilog = f"methods: {methods}"
    else:
        TOOL_ARGUMENTS[command](options)
    options.print_help()


def print_scores(cli: Any, split: str) -> None:
    """After ``test``/``validate``: the dataset's table of the scores (4 significant digits,
    constant velocity beside on a test) and where every metric is."""
    from lightning.pytorch.loggers import CSVLogger

    from safecast.reporting import render
    from safecast.reporting.headline import headline, headline_title
    from safecast.training.module import test_results

    logged = {k.replace(f"{split}/", "test/", 1): float(v)
              for k, v in cli.trainer.callback_metrics.items()}  # fmt: skip
    results = test_results(logged)
    if not results:
        return
    name = "test" if split == "test" else "validation"
    console.print(render.console(headline(results), f"{headline_title(results)}, {name} split"))
    logs = [Path(lg.log_dir) / "metrics.csv" for lg in cli.trainer.loggers
            if isinstance(lg, CSVLogger)]  # fmt: skip
    where = f"in {logs[0]}" if logs else "not kept (no CSVLogger)"
    console.print(f"every metric: {where}; --verbose also prints Lightning's table of them",
                  highlight=False)  # fmt: skip


def dispatch(argv: list[str]) -> None:
    """Run one ``safecast`` command."""
    if argv and argv[0] == "--version":
        console.print(f"safecast {safecast.__version__}", highlight=False)
        return
    if not argv or argv[0] in ("-h", "--help"):
        print_usage()
        raise SystemExit(0 if argv else 2)
    command, rest = argv[0], argv[1:]
    if command not in LIGHTNING_COMMANDS and command not in COMMANDS:
        raise ConfigError(unknown_command(command))
    asks_help = any(a in ("-h", "--help") for a in rest)
    quick = (*LIGHTNING_COMMANDS, "run", *MATRICES, *TOOL_ARGUMENTS, *OWN_HELP)
    if asks_help and "full" not in rest and command in quick:
        quick_help(command)
        raise SystemExit(0)
    rest = [a for a in rest if a != "full"] if asks_help else rest
    if command in LIGHTNING_COMMANDS:
        from safecast.training.cli import lightning_cli

        route_lightning_logs()
        cli = lightning_cli([command, *rest])
        if command in ("test", "validate"):
            print_scores(cli, "test" if command == "test" else "val")
        return
    if command not in LIGHT and not asks_help:
        route_lightning_logs()
    COMMANDS[command](rest)


def route_lightning_logs() -> None:
    """Lightning's packages print through stderr handlers of their own (every line, in their
    own format, not passed on); drop them, so that their lines go through the command line's
    handler, filtered."""
    import lightning

    for name in (
        lightning.__name__,
        f"{lightning.__name__}.fabric",
        f"{lightning.__name__}.pytorch",
    ):
        logger = logging.getLogger(name)
        logger.handlers.clear()
        logger.propagate = True


if __name__ == "__main__":
    module_main()
