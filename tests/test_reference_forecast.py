"""SafeCast's forecasts on fixed batches equal the committed reference within float tolerance.

Speed work must not change the function: ``tests/data/reference_forecasts.pt`` holds the
forecasts of seeded, untrained SafeCast and SafeCast-small on fixed synthetic highway batches
(``tests.test_model.make_batch``), written by ``python -m tests.test_reference_forecast`` at the
commit its CHANGELOG entry names. A change that alters the function on purpose regenerates it
and says so (with the k-fold that shows no loss).
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from safecast.models.safecast import SafeCast, SafeCastConfig
from tests.batch_factory import make_batch

REFERENCE = Path(__file__).parent / "data" / "reference_forecasts.pt"
CASES = {
    "full, 6 agents": ("full", {"b": 8, "n": 6, "seed": 0}),
    "full, 24 agents": ("full", {"b": 8, "n": 24, "seed": 1}),
    "small, 6 agents": ("small", {"b": 8, "n": 6, "seed": 0}),
}


def forecast(case: str) -> dict[str, torch.Tensor]:
    """One case's forecast (``traj`` and the maneuver logits) in eval mode."""
    variant, batch_args = CASES[case]
    torch.manual_seed(0)
    model = SafeCast(SafeCastConfig(variant=variant)).eval()
    with torch.no_grad():
        f = model(make_batch(**batch_args))
    return {"traj": f.traj, "lat": f.lat_logits, "lon": f.lon_logits}


@pytest.mark.parametrize("case", list(CASES))
def test_forecasts_equal_the_reference(case: str) -> None:
    reference = torch.load(REFERENCE)[case]
    got = forecast(case)
    for key, want in reference.items():
        torch.testing.assert_close(got[key], want, rtol=1e-4, atol=1e-4, msg=f"{case}: {key}")


if __name__ == "__main__":
    torch.save({case: forecast(case) for case in CASES}, REFERENCE)
    print(f"wrote {REFERENCE}")
