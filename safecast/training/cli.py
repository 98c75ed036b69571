"""LightningCLI for SafeCast with the guards a careless command line needs.

- ``test``, ``validate`` and ``predict`` need ``--ckpt_path`` (a file or ``last``; Lightning's
  ``best`` and ``hpc`` are refused); scoring the untrained weights takes an explicit
  ``--untrained true``.
- ``--ckpt_path last`` is resolved to the newest ``last*.ckpt`` in the configured checkpoint
  folders *before* the checkpoint's hyper-parameters are read, so the model is rebuilt as it
  was trained; when there is none, ``fit`` starts fresh (and says so) and the other
  subcommands stop with an error.
- ``test`` and ``validate`` refuse to score windows that the checkpoint or one of its ensemble
  members trained on, whatever the options (``safecast.training.seen_data``;
  ``--allow_training_data true`` allows it).
- A model option given on the command line that contradicts the checkpoint's hyper-parameters
  (``--model.net.init_args.config.ablation D`` with a G checkpoint) is an error naming both
  values; the YAML's model section is replaced by the checkpoint's (an 0.3/0.4 one's in today's
  layout, ``training.migration``), as Lightning does. Evaluation choices that change no weight
  (everything under ``--model.evaluation``: the point forecast, test-time mirroring, ensemble
  members, horizons) may differ from the checkpoint's.
- The network's time base is the data's: ``link_arguments`` sets ``model.net``'s ``t_f`` and
  ``dt`` from the DataModule's ``future_steps`` and ``model_rate_hz`` when the classes are
  built; a checkpoint scored on data of another time base is an error naming both.
- An option that moved in 0.5.0 (``--model.model.*``, ``--model.network``, ``--model.lr`` …) is
  an error naming where it is now (``training.migration.moved_to``).
"""

from __future__ import annotations

import json
import re
import shlex
from collections.abc import Callable, Iterable, Iterator, Mapping
from itertools import pairwise
from pathlib import Path
from typing import Any

import yaml
from jsonargparse import Namespace, lazy_instance, set_parsing_settings
from lightning.pytorch.callbacks import BasePredictionWriter, Callback, ModelCheckpoint
from lightning.pytorch.cli import LightningArgumentParser, LightningCLI
from lightning.pytorch.loggers import WandbLogger
from lightning.pytorch.utilities import rank_zero_warn

from safecast import data
from safecast.core.errors import ConfigError
from safecast.core.io import atomic_write_text, check_checkpoint, check_folder, read_utf8
from safecast.data import SUMODataModule, TrajectoryDataModule
from safecast.training.callbacks import InterruptReport
from safecast.training.checkpoints import check_time_base, distinct_checkpoints, read_checkpoint
from safecast.training.fingerprint import (
    BUDGET,
    RunFingerprint,
    code_version,
    differences,
    machine,
    resumable,
    run_options,
    stored_fingerprint,
)
from safecast.training.last_checkpoint import newest_last, resolve_last
from safecast.training.migration import legacy_options, moved_to
from safecast.training.module import SafeCastModule
from safecast.training.notes import note
from safecast.training.options import (
    RESUME_OPTION,
    RUN_OPTIONS,
    Option,
    add_options,
    verbose,
)
from safecast.training.seen_data import check_scored

DATAMODULES = [getattr(data, name) for name in data.__all__ if name.endswith("DataModule")]
"""Every DataModule, imported so that jsonargparse resolves short names (``--data
HighDDataModule``) and lists them in ``--help``."""
EVALUATING = ("test", "validate", "predict")
SCORING = ("test", "validate")
NAMED_CHECKPOINTS = ("last", "best", "hpc")
SUBCLASS_OPTIONS = ("net", "optimizer", "scheduler")
"""The model's components given by ``class_path``: ``--model.net.config.x`` is jsonargparse's
short form of ``--model.net.init_args.config.x``."""
DEFAULT_NET = "safecast.models.safecast.SafeCast"
"""The network of a command line whose configs name none (``experiments/base.yaml`` names it)."""
EVALUATION = "evaluation"
"""The model section that changes how a checkpoint is scored, not its weights
(``model.evaluation``): the command line's values win over the checkpoint's."""


class _Parsed(Exception):
    """Stops a parse-only CLI before anything is instantiated."""


Labels = Callable[[Namespace], None]
"""Relabels the logger specs of a parsed ``trainer`` section before they are built (a matrix
cell's folder and wandb group: ``runs.matrix_cell.RunLabels``)."""


RUN_OUTPUTS = ("results.json", "results.md", "run.json", "report.html", "best.ckpt", "figures")
"""What a finished ``safecast run`` leaves in its ``default_root_dir`` beside the checkpoints
(``runs.experiment.run_experiment``); ``--overwrite true`` deletes them with the checkpoints (of
a folder, the files of :data:`RUN_FIGURES` only)."""
RUN_FIGURES = re.compile(
    r"^(?:multimodal_\d+\.png|guf_noise\.png|guf_history\.png|comparison\.png|"
    r"rmse_horizon\.(?:png|csv))$"
)
"""The names of the files ``reporting.figures.write_figures`` writes into a run's ``figures/``:
``--overwrite true`` deletes these, not what a user put beside them."""


def remove_run_figures(folder: Path) -> list[Path]:
    """Delete the files of ``folder`` a run writes (:data:`RUN_FIGURES`), and the folder once
    empty; returns what is kept (files put there by hand, sub-folders)."""
    kept = []
    for path in sorted(folder.iterdir()):
        if RUN_FIGURES.match(path.name) and (path.is_symlink() or path.is_file()):
            path.unlink()
        else:
            kept.append(path)
    if not kept:
        folder.rmdir()
    return kept


def own_names(callback: ModelCheckpoint) -> re.Pattern[str]:
    """The file names ``callback`` writes: its ``filename`` with every ``{metric}`` field as any
    text (or Lightning's default ``epoch=…-step=…``), and ``last``, each with Lightning's
    ``-vN`` version suffix."""
    template = callback.filename or "{epoch}-{step}"
    literal = ".+".join(re.escape(part) for part in re.split(r"\{[^}]*\}", template))
    last = re.escape(callback.CHECKPOINT_NAME_LAST)
    return re.compile(rf"^(?:{literal}|{last})(?:-v\d+)?\.ckpt$")


class SafeCastCLI(LightningCLI):
    """``LightningCLI`` over :class:`SafeCastModule` and any :class:`TrajectoryDataModule`;
    ``labels`` relabels the configured loggers (:data:`Labels`)."""

    def __init__(
        self, args: list[str], run: bool = True, labels: Labels | None = None,
        parse_only: bool = False, tool: Callable[[LightningArgumentParser], None] | None = None,
        prog: str = "safecast", extra: Mapping[str, Option] | None = None, linked: bool = True,
    ) -> None:  # fmt: skip
        configured = check_config_files(args)
        check_moved_options(args)
        self._argv = list(args)
        self._extra = dict(extra or {})
        self._labels = labels
        self._run = run
        self._tool = tool
        self._linked = linked
        self._parse_only = parse_only
        self.options: dict[str, Any] | None = None
        """The run's fingerprinted options (``safecast.training.fingerprint``), as configured."""
        # The configs' absolute interpolations (${trainer.default_root_dir}) resolve inside the
        # subcommand's section, after every config and command-line option is merged.
        set_parsing_settings(omegaconf_absolute_to_relative_paths=True)
        super().__init__(
            SafeCastModule,
            TrajectoryDataModule,
            subclass_mode_data=True,
            args=with_default_network(list(args), configured),
            run=run,
            save_config_kwargs={"overwrite": True},
            # a parser error raises (``safecast.cli.main`` prints it as one line), no usage text
            parser_kwargs={"parser_mode": "omegaconf+", "prog": prog, "exit_on_error": False},
        )

    def after_fit(self) -> None:
        """``fit`` writes ``run.json`` in its ``default_root_dir`` as ``run`` does: the command,
        its resolved options, the checkpoints, the budget reached, the code and the machine."""
        trainer = self.trainer
        folders = self.checkpoint_folders()
        best = trainer.checkpoint_callback.best_model_path if trainer.checkpoint_callback else ""
        record = {
            "command": shlex.join(["safecast", *self._argv]),
            "best checkpoint": best or None,
            "last checkpoint": str(newest_last(folders) or "") or None,
            "budget": f"max_epochs {trainer.max_epochs}, {trainer.current_epoch} epochs, "
            f"{trainer.global_step} steps",
            "code": code_version(),
            "machine": machine(),
            "options": self.options,
        }
        root = Path(trainer.default_root_dir)
        atomic_write_text(root / "run.json", json.dumps(record, indent=2, default=str))
        note(f"run: {root / 'run.json'}; checkpoints in {', '.join(map(str, folders))}")

    def _prepare_subcommand_parser(
        self, klass: type, subcommand: str, **kwargs: Any
    ) -> LightningArgumentParser:
        """Lightning's subcommand parser; ``test``/``validate`` print Lightning's table of every
        metric only with ``--verbose`` (``safecast.cli.main`` prints the dataset's table)."""
        parser = super()._prepare_subcommand_parser(klass, subcommand, **kwargs)
        if subcommand in SCORING:
            parser.set_defaults(verbose=verbose())
        return parser

    def add_arguments_to_parser(self, parser: LightningArgumentParser) -> None:
        add_options(parser, RUN_OPTIONS)
        add_options(parser, self._extra)
        if self._linked:
            parser.link_arguments(
                "data.future_steps", "model.net.init_args.config.t_f", apply_on="instantiate"
            )
            parser.link_arguments(
                "data.model_rate_hz", "model.net.init_args.config.dt", compute_fn=model_step,
                apply_on="instantiate",
            )  # fmt: skip
        if self._tool is not None:
            parser.set_defaults(data=lazy_instance(SUMODataModule))
            self._tool(parser)
        elif not self._run:
            add_options(parser, RESUME_OPTION)

    def _section(self) -> Namespace:
        subcommand = self.config.get("subcommand")
        return self.config[subcommand] if subcommand else self.config

    def before_instantiate_classes(self) -> None:
        section = self._section()
        reset_network_config(section)
        if self._labels is not None:
            self._labels(section.trainer)
        if self.options is None:
            self.options = run_options(section)
        check_folders(section)
        if self._parse_only:
            raise _Parsed

    def instantiate_classes(self) -> None:
        super().instantiate_classes()
        for logger in getattr(self.trainer, "loggers", []):
            if isinstance(logger, WandbLogger):  # Lightning 2.6 passes anonymous=None, which
                logger._wandb_init.pop("anonymous", None)  # wandb 0.31 warns has no effect
        if self._tool is None and self.subcommand in (None, "fit"):  # fit, run, matrix cells
            check_budget(self._section().trainer, bool(self.model.hparams.init_checkpoint))
            self.model.configure_optimizers()  # a refused optimizer setting, before any data
        if self.subcommand == "predict":
            check_writer(self.trainer.callbacks)
        if self.subcommand == "fit":
            ckpt_path = self.prepare_fit(self.config.fit.get("ckpt_path"))
            self.config.fit.ckpt_path = self.config_init.fit.ckpt_path = ckpt_path
        elif self.subcommand in EVALUATING:
            ckpt_path = self.config[self.subcommand].get("ckpt_path")
            members = self.model.evaluation.ensemble_members
            if ckpt_path not in (None, *NAMED_CHECKPOINTS):
                checkpoint = read_checkpoint(ckpt_path, "--ckpt_path")
                check_time_base(ckpt_path, "--ckpt_path", checkpoint, self.model.net)
                distinct_checkpoints([ckpt_path, *members], "model.evaluation.ensemble_members")
            if self.subcommand in SCORING:
                self.check_scored(ckpt_path)

    def check_scored(self, ckpt_path: str | None) -> None:
        """Refuse a ``test``/``validate`` whose split holds windows that the checkpoint or one of
        its ensemble members trained on (``safecast.training.seen_data``), unless
        ``--allow_training_data true``."""
        if self._section().get("allow_training_data") or ckpt_path in (None, *NAMED_CHECKPOINTS):
            return
        members = self.model.evaluation.ensemble_members
        networks = [("--ckpt_path", ckpt_path)]
        networks += [("model.evaluation.ensemble_members", str(m)) for m in members]
        split = "val" if self.subcommand == "validate" else "test"
        check_scored(self.datamodule, split, networks, self.options or {})

    def checkpoint_folders(self) -> list[Path]:
        """The folders of the trainer's ``ModelCheckpoint`` callbacks."""
        folders = {
            Path(cb.dirpath)
            for cb in self.trainer.checkpoint_callbacks
            if isinstance(cb, ModelCheckpoint) and cb.dirpath
        }
        return sorted(folders)

    def prepare_fit(self, ckpt_path: str | None) -> str | None:
        """Guard a ``fit`` and return the checkpoint it resumes (None: a fresh start).

        A fine-tuning (``model.init_checkpoint``) must not validate (nor, in a ``run``, test)
        on windows its initial network trained on (``check_scored``), unless
        ``--allow_training_data true``. Resuming (``ckpt_path``: a file, or ``last``, the
        newest ``last*.ckpt`` of the checkpoint folders) needs the checkpoint's run fingerprint
        to be this configuration's; a fresh start, or resuming a checkpoint of another folder,
        needs checkpoint folders without another run's checkpoints (:meth:`claim_folders`).
        Every checkpoint written from now on carries this run's fingerprint."""
        options = self.options or {}
        folders = self.checkpoint_folders()
        if ckpt_path == "last":
            ckpt_path = resolve_last(folders, fresh_start=True)
        if ckpt_path is not None and ckpt_path not in NAMED_CHECKPOINTS:
            checkpoint = check_checkpoint(ckpt_path, "--ckpt_path")
            if moved := legacy_options(checkpoint.get("hyper_parameters") or {}):
                raise ConfigError(
                    f"--ckpt_path {ckpt_path} was written by safecast 0.4 or earlier, whose "
                    f"{', '.join(moved)} moved in 0.5.0 (see CHANGELOG.md): test it, fine-tune "
                    "from it (--model.init_checkpoint) or start a new run; its fit cannot resume"
                )
            stored = stored_fingerprint(checkpoint)
            if stored is None:
                rank_zero_warn(f"{ckpt_path} records no run fingerprint: its options are unchecked")
            elif not resumable(options, stored["options"]):
                changed = differences(options, stored["options"], ignore=BUDGET)
                raise ConfigError(
                    f"--ckpt_path {ckpt_path} belongs to a run with other options ({changed}): "
                    "resume it with its own "
                    "options, or start a new run (another --trainer.default_root_dir, or "
                    "--overwrite true to replace it)"
                )
        start = self.model.hparams.init_checkpoint
        if start and not self._section().get("allow_training_data"):
            for split in ("val", "test") if self._run else ("val",):
                check_scored(self.datamodule, split, [("model.init_checkpoint", start)], options)
        ours = {folder.resolve() for folder in folders}
        if ckpt_path is None or (
            ckpt_path not in NAMED_CHECKPOINTS and Path(ckpt_path).resolve().parent not in ours
        ):  # a new run in these folders (Lightning resolves its named checkpoints in them)
            self.claim_folders(folders, ckpt_path)
        self.trainer.callbacks += [RunFingerprint(options), InterruptReport()]
        return ckpt_path

    def claim_folders(self, folders: list[Path], resumed: str | None) -> None:
        """A run starting in ``folders`` (fresh, or resuming ``resumed`` from elsewhere): they
        must hold no other run's checkpoints, unless ``--overwrite true``, which deletes those
        checkpoints and the earlier run's outputs in ``default_root_dir`` (:data:`RUN_OUTPUTS`;
        in ``figures/`` only the files a run writes) and says what it deleted and kept. A
        checkpoint whose name no configured ``ModelCheckpoint`` writes (a copy made by hand) is
        never deleted: it stops the run."""
        held = [p for folder in folders for p in sorted(folder.glob("*.ckpt"))]
        held = [p for p in held if resumed is None or not p.samefile(resumed)]
        if not held:
            return
        if not self._section().get("overwrite"):
            names = ", ".join(p.name for p in held[:4])
            into = f"; resuming {resumed} there would overwrite them" if resumed else ""
            raise ConfigError(
                f"{held[0].parent} already holds another run's checkpoints ({names}){into}: "
                "resume that run with --ckpt_path last, replace it with --overwrite true, or "
                "give another --trainer.default_root_dir"
            )
        named = [own_names(cb) for cb in self.trainer.checkpoint_callbacks]
        foreign = [p for p in held if not any(pattern.match(p.name) for pattern in named)]
        if foreign:
            raise ConfigError(
                f"--overwrite true: {foreign[0].parent} also holds "
                f"{', '.join(p.name for p in foreign[:4])}, which no checkpoint callback of this "
                "run writes (a copy by hand?): move them away, or give another "
                "--trainer.default_root_dir"
            )
        root = Path(self.trainer.default_root_dir)
        outputs = [root / name for name in RUN_OUTPUTS if (root / name).is_symlink()
                   or (root / name).exists()]  # fmt: skip
        gone, kept = [], []
        for path in [*held, *outputs]:
            if path.is_dir() and not path.is_symlink():
                kept += remove_run_figures(path)
                gone.append(f"{path.name}/ (its figures)")
            else:
                path.unlink()
                gone.append(path.name)
        note(f"--overwrite true: deleted the earlier run's {', '.join(gone)}")
        if kept:
            note(f"--overwrite true: kept {', '.join(map(str, kept))}, which no run writes")

    def _parse_ckpt_path(self) -> None:
        subcommand = self.config.get("subcommand")
        if not subcommand:
            return
        section = self.config[subcommand]
        ckpt_path = section.get("ckpt_path")
        if ckpt_path is None:
            if subcommand in EVALUATING and not section.get("untrained"):
                raise ConfigError(
                    f"`safecast {subcommand}` needs --ckpt_path (a checkpoint file or 'last'); "
                    "add --untrained true to score untrained weights on purpose"
                )
            return
        if subcommand in EVALUATING and ckpt_path in NAMED_CHECKPOINTS and ckpt_path != "last":
            raise ConfigError(
                f"--ckpt_path {ckpt_path}: `safecast {subcommand}` takes the checkpoint file to "
                "score (a run's best.ckpt, say) or 'last'"
            )
        if ckpt_path == "last":
            section.ckpt_path = ckpt_path = self._find_last(section, subcommand)
            if ckpt_path is None:
                return
        self.options = run_options(section)
        if ckpt_path not in NAMED_CHECKPOINTS:
            check_checkpoint(ckpt_path, "--ckpt_path")
        given = self._command_line_model_options(section)
        if Path(ckpt_path).is_file():
            hparams = read_checkpoint(ckpt_path, "--ckpt_path").get("hyper_parameters") or {}
            hparams = {k: v for k, v in hparams.items() if not k.startswith("_")}
            if hparams:
                update = {subcommand: {"model": hparams}}
                self.config = self.parser.parse_object(update, self.config)
        model = self.config[subcommand].model
        for key in [key for key in given if key.split(".")[0] == EVALUATION]:
            model[key] = given.pop(key)
        self._check_contradictions(given, self.config[subcommand], ckpt_path)

    def _find_last(self, section: Namespace, subcommand: str) -> str | None:
        """``--ckpt_path last`` (:func:`resolve_last`) in the folders of the configured
        ``ModelCheckpoint``s, read from the parsed configuration before any is built."""
        folders = {
            Path(cb.init_args.dirpath)
            for cb in section.trainer.get("callbacks") or []
            if isinstance(cb, Namespace)
            and str(cb.get("class_path", "")).endswith("ModelCheckpoint")
            and cb.init_args.get("dirpath")
        }
        return resolve_last(folders, fresh_start=subcommand == "fit")

    def _command_line_model_options(self, section: Namespace) -> dict[str, Any]:
        """``{dotted key: value}`` of the ``--model.*`` options on the command line (a
        component's short form, ``net.config.x``, as ``net.init_args.config.x``)."""
        keys = []
        for arg in self._argv:
            if arg.startswith("--model."):
                key = arg[len("--model.") :].split("=", 1)[0]
                head, _, rest = key.partition(".")
                if head in SUBCLASS_OPTIONS and rest and not rest.startswith("init_args"):
                    key = f"{head}.init_args.{rest}"
                keys.append(key)
        model = section.model
        return {key: model.get(key) for key in keys if model.get(key) is not None}

    @staticmethod
    def _check_contradictions(given: dict[str, Any], section: Namespace, ckpt_path: str) -> None:
        for key, value in given.items():
            stored = section.model.get(key)
            if stored != value:
                raise ConfigError(
                    f"--model.{key} {value!r} contradicts the checkpoint {ckpt_path} "
                    f"(model.{key} = {stored!r}); drop the option or pick a matching checkpoint"
                )


def config_paths(argv: Iterable[str]) -> list[Path]:
    """The files the ``--config``/``-c`` options of ``argv`` name (values that are no file,
    e.g. inline YAML, are left to the parser)."""
    args = list(argv)
    values = [v for flag, v in pairwise(args) if flag in ("--config", "-c")]
    values += [a.split("=", 1)[1] for a in args if a.startswith("--config=")]
    return [Path(v) for v in values if Path(v).is_file()]


def check_config_files(argv: Iterable[str]) -> list[str]:
    """Every ``--config`` file of ``argv``, and every config it includes (``config:``), holds a
    YAML mapping: a syntax error is a ``ConfigError`` naming the file, line and column, an
    empty file one saying so (the parser would name neither); an option that moved in 0.5.0 is
    one naming where it is now. Returns the dotted keys the files set (``model.net.class_path``,
    ``trainer.max_epochs``)."""
    pending, seen, keys = config_paths(argv), set(), []
    while pending:
        path = pending.pop()
        if not path.is_file() or path.resolve() in seen:
            continue
        seen.add(path.resolve())
        node = _yaml_node(path)
        if node is None:
            raise ConfigError(f"{path} is empty: a config is a YAML mapping of options")
        if not isinstance(node, yaml.MappingNode):
            raise ConfigError(f"{path}: expected a YAML mapping of options, not a {node.id}")
        for key, value in node.value:
            if key.value == "config":
                items = value.value if isinstance(value, yaml.SequenceNode) else [value]
                pending += [
                    path.parent / item.value for item in items if isinstance(item, yaml.ScalarNode)
                ]
                continue
            dotted = list(_dotted(value, key.value)) if isinstance(value, yaml.MappingNode) else []
            keys += dotted or [key.value]
            for option in dotted if key.value == "model" else []:
                if where := moved_to(option):
                    raise ConfigError(f"{path}: {option} moved in 0.5.0 to {where}")
    return keys


def with_default_network(argv: list[str], configured: Iterable[str]) -> list[str]:
    """``argv`` with SafeCast as ``--model.net`` when neither it nor its configs (their dotted
    keys ``configured``) name a network, as a command line without configs builds it
    (``experiments/base.yaml`` names it)."""
    options = [a.split("=", 1)[0] for a in argv if a.startswith("--model.net")]
    if options or any(key == "model.net" or key.startswith("model.net.") for key in configured):
        return argv
    at = 1 if argv and not argv[0].startswith("-") else 0  # after a subcommand
    return [*argv[:at], f"--model.net={DEFAULT_NET}", *argv[at:]]


def _dotted(node: yaml.MappingNode, prefix: str) -> Iterator[str]:
    """The dotted keys of a YAML mapping's values (of nested mappings', their own)."""
    for key, value in node.value:
        dotted = f"{prefix}.{key.value}"
        if isinstance(value, yaml.MappingNode):
            yield from _dotted(value, dotted)
        else:
            yield dotted


LINKED = re.compile(r"^model\.net\.(?:init_args\.)?config\.(t_f|dt)$")
"""The network's time base, which the data sets (``link_arguments``): not an option to type."""


def reset_network_config(section: Namespace) -> None:
    """``model.net.init_args.config: null`` (how a class change drops the settings of the
    network before it, since every network takes a ``config``) is the network's own defaults:
    a config of the time base alone, which the links then set (a link sets only a key that is
    there)."""
    net = section.get("model", Namespace()).get("net")
    init = net.get("init_args") if isinstance(net, Namespace) else None
    if isinstance(init, Namespace) and "config" in init and init.config is None:
        init.config = Namespace(t_f=None, dt=None)


def check_moved_options(argv: Iterable[str]) -> None:
    """An option of ``argv`` that moved in 0.5.0 (``--model.model.ablation``, ``--model.lr``, …)
    is a ``ConfigError`` naming where it is now; so is the network's time base (:data:`LINKED`),
    which the data gives."""
    for arg in argv:
        if arg.startswith("--model."):
            option = arg[2:].split("=", 1)[0]
            if where := moved_to(option):
                raise ConfigError(f"--{option} moved in 0.5.0 to {where}")
            if linked := LINKED.match(option):
                raise ConfigError(
                    f"--{option}: the network's {linked.group(1)} is the data's (window.fut_len, "
                    "frame rate / window.step), linked when it is built: set the data's window"
                )


def model_step(rate_hz: float) -> float:
    """The network's step ``dt`` (s) at the data's model rate."""
    return 1.0 / rate_hz


def _yaml_node(path: Path) -> yaml.Node | None:
    """The YAML document of ``path``, composed, not constructed (None: empty); a syntax error
    is a ``ConfigError`` naming the file and the place, bytes that are not UTF-8 a
    ``DataFormatError`` naming the file and line."""
    text = read_utf8(path)
    try:
        return yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as error:
        where = _place(error.problem_mark, ",")
        context = ""
        if error.context:
            context = f" ({error.context}{_place(error.context_mark, ' from')})"
        raise ConfigError(f"{path}{where}: not valid YAML: {error.problem}{context}") from None
    except yaml.YAMLError as error:
        raise ConfigError(f"{path}: not valid YAML: {error}") from None


def _place(mark: yaml.Mark | None, lead: str) -> str:
    """`` line L, column C`` of a YAML mark (1-based) after ``lead``; empty without one."""
    return f"{lead} line {mark.line + 1}, column {mark.column + 1}" if mark else ""


def check_folders(section: Namespace) -> None:
    """``trainer.default_root_dir`` and ``data.init_args.cache_dir``, when set, must be folders
    or paths to create ones at: one that is, or lies under, a regular file is a ``ConfigError``
    naming the option at start-up (Lightning's loggers and the cache stopped with a
    ``NotADirectoryError``)."""
    data = section.get("data")
    init = data.get("init_args") if isinstance(data, Namespace) else None
    folders = {
        "trainer.default_root_dir": section.trainer.get("default_root_dir"),
        "data.init_args.cache_dir": init.get("cache_dir") if isinstance(init, Namespace) else None,
    }
    for option, path in folders.items():
        if path:
            check_folder(path, option)


def check_writer(callbacks: Iterable[Callback]) -> None:
    """``predict`` writes its forecasts through a prediction writer callback: without one it
    would compute them and write nothing, so that is a ``ConfigError`` saying how to add it."""
    if not any(isinstance(cb, BasePredictionWriter) for cb in callbacks):
        raise ConfigError(
            "`safecast predict` writes nothing without a writer: add "
            "--trainer.callbacks+=safecast.training.prediction.PredictionWriter "
            "--trainer.callbacks.output_dir=<folder>"
        )


def check_budget(trainer: Namespace, initialised: bool = False) -> None:
    """A training run needs a finite budget it can spend: ``trainer.max_epochs`` >= 1,
    ``trainer.max_steps`` > 0 or a ``trainer.max_time``. Anything else is a ``ConfigError``
    naming the options: a limit of 0 trains nothing, -1 (no limit) trains forever, and
    ``max_epochs`` null with no other limit trains Lightning's default of 1000 epochs. Only a
    run that starts from ``model.init_checkpoint`` (``initialised``) may train 0 epochs: it then
    tests those weights as they are (the ``zero_shot`` matrix method)."""
    epochs, steps = trainer.get("max_epochs"), trainer.get("max_steps")
    if initialised and epochs == 0:
        return
    for name, limit in (("max_epochs", epochs), ("max_steps", steps)):
        if limit == 0:
            raise ConfigError(f"trainer.{name} = 0 trains nothing: {BUDGET_HINT}")
    if (epochs or 0) < 1 and (steps or 0) <= 0 and not trainer.get("max_time"):
        trains = "forever" if epochs is not None else "Lightning's default of 1000 epochs"
        raise ConfigError(
            f"trainer.max_epochs = {'null' if epochs is None else epochs} with no "
            f"trainer.max_steps or trainer.max_time trains {trains}: {BUDGET_HINT}"
        )


BUDGET_HINT = "set trainer.max_epochs >= 1 (or a trainer.max_steps > 0 or trainer.max_time budget)"
"""How to give a training run a finite budget (:func:`check_budget`)."""


def lightning_cli(
    argv: list[str], run: bool = True, labels: Labels | None = None, prog: str = "safecast",
    extra: Mapping[str, Option] | None = None,
) -> SafeCastCLI:  # fmt: skip
    """The CLI for ``argv`` (omegaconf interpolation in the YAML configs); ``labels`` relabels
    its loggers; ``prog`` names the command in its usage text; ``extra``: options ``argv`` may
    hold beside the run's (a matrix command's own), which the run itself ignores."""
    return SafeCastCLI(argv, run=run, labels=labels, prog=prog, extra=extra)


def tool_cli(
    argv: list[str], arguments: Callable[[LightningArgumentParser], None], prog: str,
    data_only: bool = False,
) -> SafeCastCLI:  # fmt: skip
    """The command line of a data or model tool (``data-stats``, ``plot-sample``, ``figures``):
    the experiment's own options, configs read exactly as ``fit`` reads them (the SUMO default
    dataset when none names a DataModule), plus the tool's (``arguments`` adds them), in one
    parser. ``data_only``: the tool reads the data alone, so the module it builds (unused) keeps
    the configured time base instead of the data's, and its evaluation is not held to it."""
    return SafeCastCLI(argv, run=False, tool=arguments, prog=prog, linked=not data_only)


def _parsed(
    argv: list[str], extra: Mapping[str, Option] | None = None, prog: str = "safecast"
) -> SafeCastCLI:
    """A ``run=False`` CLI for ``argv`` stopped after parsing: nothing is built."""
    cli = SafeCastCLI.__new__(SafeCastCLI)
    try:
        SafeCastCLI.__init__(cli, argv, run=False, parse_only=True, extra=extra, prog=prog)
    except _Parsed:
        return cli
    raise RuntimeError("a parse-only CLI went past parsing")


def parsed_options(argv: list[str], extra: Mapping[str, Option] | None = None) -> dict[str, Any]:
    """The fingerprinted options of the configuration ``argv`` gives, parsed only."""
    return _parsed(argv, extra).options or {}


def parsed_config(
    argv: list[str], extra: Mapping[str, Option] | None = None, prog: str = "safecast"
) -> Namespace:
    """The resolved configuration ``argv`` gives (configs, includes, interpolations and
    options merged by the CLI's own parser), parsed only."""
    return _parsed(argv, extra, prog).config
