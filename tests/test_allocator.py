"""The CLI's malloc settings apply on glibc and are skipped, not failed, elsewhere."""

from __future__ import annotations

import sys

import pytest

from safecast import allocator


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc mallopt is Linux only")
def test_settings_apply_on_glibc() -> None:
    assert allocator.keep_freed_memory()


def test_refused_and_foreign_platforms_report_false(monkeypatch) -> None:
    m_mxfast_above_its_maximum = (1, 10**9)
    monkeypatch.setattr(allocator, "SETTINGS", (m_mxfast_above_its_maximum,))
    if sys.platform.startswith("linux"):
        assert allocator.keep_freed_memory() is False
    monkeypatch.setattr(allocator.sys, "platform", "darwin")
    assert allocator.keep_freed_memory() is False
