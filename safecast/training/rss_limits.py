"""The run's RSS limits, estimated in one place: from the training split at the start of
``fit`` (paper, "Data-driven RSS Parameter Examination")."""

from __future__ import annotations

from lightning import LightningDataModule

from safecast.data.accelerations import training_accelerations
from safecast.data.datamodule import TrajectoryDataModule
from safecast.safety.params import RSSParams, estimate_rss_params
from safecast.training.notes import note


def training_split_limits(datamodule: LightningDataModule | None, base: RSSParams) -> RSSParams:
    """The RSS limits of the training split of ``datamodule`` (set up): ``estimate_rss_params``
    of its targets' accelerations over ``base`` (which gives ρ, μ and any limit without data);
    ``base`` itself, said, without a trajectory DataModule or without any acceleration."""
    if not isinstance(datamodule, TrajectoryDataModule):
        note("no trajectory DataModule: the RSS limits are model.rss as configured")
        return base
    lon, lat = training_accelerations(datamodule.sets, datamodule.split)
    if not lon.size or not lat.size:
        note("no training accelerations: the RSS limits are model.rss as configured")
        return base
    return estimate_rss_params(lon, lat, base=base)
