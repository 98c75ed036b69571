"""Names the benchmarks import, found in the package of any revision they time: this tree's
role folders, or the flat layout before 0.2.0 (``make bench-compare`` runs this tree's
benchmark scripts against older revisions' packages)."""

from __future__ import annotations

import importlib
import inspect
from pathlib import Path
from typing import Any

import safecast

PLACES = {
    "collate": ("safecast.core.contract", "safecast.data.contract"),
    "SafeCast": ("safecast.models.safecast", "safecast.model"),
    "SafeCastConfig": ("safecast.models.safecast", "safecast.model"),
    "SafeCastModule": ("safecast.training.module", "safecast.lit"),
    "parameter_table": ("safecast.models.safecast", "safecast.model"),
    "ConstantVelocity": ("safecast.models.baselines", "safecast.baselines"),
    "CSLSTM": ("safecast.models.cslstm", "safecast.nn.cslstm"),
    "CSLSTMConfig": ("safecast.models.cslstm", "safecast.nn.cslstm"),
}


def find(name: str) -> Any:
    """``name`` from the first of its modules that the imported ``safecast`` package holds
    itself (an editable install's finder would otherwise supply a module of another checkout
    that the older package lacks)."""
    package = Path(safecast.__file__).resolve().parent
    for place in PLACES[name]:
        try:
            module = importlib.import_module(place)
        except ModuleNotFoundError:
            continue
        if Path(module.__file__).resolve().is_relative_to(package):
            return getattr(module, name)
    raise ImportError(f"{name}: none of {PLACES[name]} in the safecast at {package}")


def training_module(horizons: tuple[float, ...], config: Any, **options: Any) -> Any:
    """A fresh ``SafeCastModule`` of SafeCast ``config`` reporting ``horizons``: the network
    injected (0.5.0 on) or built from ``model`` on ``rate_hz`` (before); the horizons through
    ``model.evaluation`` (0.3.0 on) or the module's own ``horizons_s`` (before)."""
    module = find("SafeCastModule")
    parameters = inspect.signature(module).parameters
    if "net" in parameters:
        options["net"] = find("SafeCast")(config)
    else:
        options.update(model=config, rate_hz=1.0 / config.dt)
    if "evaluation" not in parameters:
        return module(horizons_s=horizons, **options)
    from safecast.evaluation.protocol import Evaluation

    return module(evaluation=Evaluation(horizons_s=horizons), **options)


def module_optimiser(module: Any) -> Any:
    """The optimiser ``module.configure_optimizers()`` gives (alone or in its dict), so that a
    benchmark steps the one training steps."""
    configured = module.configure_optimizers()
    return configured["optimizer"] if isinstance(configured, dict) else configured
