"""Ensembles of independently trained networks (``model.evaluation.ensemble_members``): the
forecast is the average of the members', a single-network checkpoint keeps the members, and
``fit`` and a different network are refused."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from safecast.core.augment import mirror
from safecast.core.errors import ConfigError
from safecast.core.forecast import Forecast
from safecast.evaluation.protocol import Evaluation
from safecast.models.safecast import SafeCastConfig
from safecast.training.loading import load_module
from safecast.training.module import SafeCastModule
from tests.batch_factory import make_batch
from tests.module_factory import safecast_module


def _saved(tmp_path: Path, seed: int, **options: object) -> tuple[SafeCastModule, Path]:
    torch.manual_seed(seed)
    module = safecast_module(**options).eval()
    path = tmp_path / f"seed{seed}.ckpt"
    torch.save({"state_dict": module.state_dict()}, path)
    return module, path


def _restored(path: Path, **options: object) -> SafeCastModule:
    """A module restored from ``path`` as ``trainer.test(ckpt_path=...)`` does."""
    module = safecast_module(**options).eval()
    checkpoint = torch.load(path, weights_only=False)
    module.on_load_checkpoint(checkpoint)
    module.load_state_dict(checkpoint["state_dict"])
    return module


def _assert_same(a: Forecast, b: Forecast) -> None:
    torch.testing.assert_close(a.traj, b.traj)
    torch.testing.assert_close(a.mode_log_probs(), b.mode_log_probs())


def test_ensemble_forecast_is_the_average_of_its_members(tmp_path: Path) -> None:
    first, first_path = _saved(tmp_path, 0)
    second, second_path = _saved(tmp_path, 1)
    batch = make_batch(b=4)
    ensemble = _restored(first_path, evaluation=Evaluation(ensemble_members=(str(second_path),)))
    with torch.no_grad():
        out, a, b = ensemble(batch), first(batch), second(batch)
        _assert_same(out, Forecast.average([a, b]))
        assert not torch.allclose(out.traj, a.traj)
        flipped = mirror(batch, torch.ones(4, dtype=torch.bool))
        tta = _restored(
            first_path,
            evaluation=Evaluation(ensemble_members=(str(second_path),), test_time_mirror=True),
        )
        mirrored = [first(flipped).mirrored(), second(flipped).mirrored()]
        _assert_same(tta(batch), Forecast.average([a, b, *mirrored]))
        alone = _restored(first_path, evaluation=Evaluation(ensemble_members=(str(first_path),)))
        _assert_same(alone(batch), a)


def test_forecast_average_of_copies_is_the_forecast() -> None:
    g = torch.Generator().manual_seed(0)
    traj = torch.randn(2, 9, 3, 5, generator=g)
    out = Forecast(traj, torch.randn(2, 3, generator=g), torch.randn(2, 3, generator=g))
    _assert_same(Forecast.average([out, out]), out)
    with pytest.raises(ValueError, match="no forecast"):
        Forecast.average([])


def test_ensemble_refuses_fit_and_a_different_network(tmp_path: Path) -> None:
    _, path = _saved(tmp_path, 0)
    with pytest.raises(ConfigError, match="evaluation option"):
        safecast_module(evaluation=Evaluation(ensemble_members=(str(path),))).setup("fit")
    _, small = _saved(tmp_path, 1, config=SafeCastConfig(variant="small"))
    with pytest.raises(ConfigError, match=rf"ensemble_members: {small}.*different network"):
        safecast_module(evaluation=Evaluation(ensemble_members=(str(small),)))
    with pytest.raises(ConfigError, match="no such checkpoint file"):
        safecast_module(evaluation=Evaluation(ensemble_members=(str(tmp_path / "missing.ckpt"),)))


def _lightning_checkpoint(tmp_path: Path, seed: int) -> tuple[SafeCastModule, Path]:
    """A module and its checkpoint as ``fit`` writes them (weights and hyper-parameters)."""
    import lightning

    torch.manual_seed(seed)
    module = safecast_module().eval()
    path = tmp_path / f"run{seed}.ckpt"
    torch.save({"state_dict": module.state_dict(), "hyper_parameters": dict(module.hparams),
                "pytorch-lightning_version": lightning.__version__}, path)  # fmt: skip
    return module, path


def test_an_ensemble_checkpoint_tests_as_its_members_average(tmp_path: Path) -> None:
    from safecast.runs.ensemble import write_ensemble

    (a, first), (b, second), (c, third) = (_lightning_checkpoint(tmp_path, s) for s in (0, 1, 2))
    out = write_ensemble(str(first), [str(second), str(third)], tmp_path / "ensemble.ckpt")
    for path in (first, second, third):  # the ensemble holds every member's weights
        path.unlink()
    ensemble = load_module(str(out))
    assert ensemble.hparams.ensemble_size == 2 and not ensemble.evaluation.ensemble_members
    batch = make_batch(b=3)
    with torch.no_grad():
        _assert_same(ensemble(batch), Forecast.average([a(batch), b(batch), c(batch)]))
    torch.manual_seed(4)
    other = safecast_module(SafeCastConfig(variant="small"))
    wrong = tmp_path / "small.ckpt"
    torch.save({"state_dict": other.state_dict(), "hyper_parameters": dict(other.hparams)}, wrong)
    _, first = _lightning_checkpoint(tmp_path, 0)
    with pytest.raises(
        ConfigError,
        match=rf"--members: {wrong} holds a different network \(net.init_args.config.variant",
    ):
        write_ensemble(str(first), [str(wrong)], tmp_path / "bad.ckpt")
    assert not (tmp_path / "bad.ckpt").exists()
