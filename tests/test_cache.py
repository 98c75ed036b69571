"""Preprocessing cache: keyed by file content and settings, written atomically."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from safecast.core.errors import ConfigError
from safecast.core.io import cache_root
from safecast.data import cache
from safecast.data.ngsim import read_ngsim
from safecast.data.samples import WindowConfig, build_samples
from tests.ngsim_factory import scene, write_raw


def _build(path, window):
    def build():
        tracks, report = read_ngsim(path)
        return [build_samples(t, window) for t in tracks], {"drops": report.to_dict()}

    return build


def test_round_trip_and_reuse(tmp_path):
    path = write_raw(tmp_path / "rec.txt", scene())
    w = WindowConfig()
    calls = []

    def build():
        calls.append(1)
        return _build(path, w)()

    entry = cache.entry_path(path, "ngsim", {"w": w.to_dict()}, tmp_path)
    first, _ = cache.cached_samples(entry, build)
    cache.ensure_samples(entry, build)
    second, extra = cache.cached_samples(entry, build)
    assert len(calls) == 1
    assert extra["drops"]["total_rows"] == len(scene())
    for name in ("target", "frame", "lat", "lon", "nbr_ptr", "nbr"):
        np.testing.assert_array_equal(getattr(first[0], name), getattr(second[0], name))
    np.testing.assert_array_equal(first[0].dense.kin, second[0].dense.kin)
    assert second[0].config == w


def test_key_changes_with_content_and_settings(tmp_path):
    path = write_raw(tmp_path / "rec.txt", scene())
    k1 = cache.cache_key(path, "ngsim", {"stride": 1})
    assert k1 != cache.cache_key(path, "ngsim", {"stride": 2})
    write_raw(path, scene(seed=5))
    assert k1 != cache.cache_key(path, "ngsim", {"stride": 1})


def test_killed_write_leaves_no_trusted_entry(tmp_path, monkeypatch):
    path = write_raw(tmp_path / "rec.txt", scene())
    sets, extra = _build(path, WindowConfig())()
    target = tmp_path / "samples" / "rec-key.npz"

    def killed(handle, **arrays):
        handle.write(b"partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez", killed)
    with pytest.raises(KeyboardInterrupt):
        cache.save(sets, target, extra)
    assert not target.exists()
    assert list(target.parent.iterdir()) == []


def _entry(tmp_path, rows=None):
    path = write_raw(tmp_path / "rec.txt", scene() if rows is None else rows)
    w = WindowConfig()
    return cache.entry_path(path, "ngsim", {"w": w.to_dict()}, tmp_path), _build(path, w)


def _truncate(entry):
    entry.write_bytes(entry.read_bytes()[: entry.stat().st_size // 2])


def _flip_a_bit(entry):
    data = bytearray(entry.read_bytes())
    data[len(data) // 3] ^= 0x10
    entry.write_bytes(bytes(data))


def _empty(entry):
    entry.write_bytes(b"")


@pytest.mark.parametrize("damage", [_truncate, _flip_a_bit, _empty], ids=lambda f: f.__name__)
def test_corrupt_cache_entry_is_reported_deleted_and_rebuilt(tmp_path, caplog, damage):
    entry, build = _entry(tmp_path)
    first, _ = cache.cached_samples(entry, build)
    damage(entry)
    with caplog.at_level("WARNING", logger="safecast.data"):
        again, extra = cache.cached_samples(entry, build)
    assert f"{entry}: unreadable cache entry" in caplog.text
    np.testing.assert_array_equal(first[0].nbr, again[0].nbr)
    assert cache.load(entry)[1] == extra


def test_cache_entry_with_another_source_key_is_rebuilt(tmp_path, caplog):
    entry, build = _entry(tmp_path)
    other = entry.with_name("rec-000000000000000000000000.npz")
    cache.cached_samples(other, build)
    os.replace(other, entry)
    calls = []

    def counting():
        calls.append(1)
        return build()

    with caplog.at_level("WARNING", logger="safecast.data"):
        cache.cached_samples(entry, counting)
    assert calls == [1] and "StaleEntry" in caplog.text
    cache.cached_samples(entry, counting)
    assert calls == [1]


def test_stale_part_files_are_removed_and_fresh_ones_kept(tmp_path):
    entry, build = _entry(tmp_path)
    entry.parent.mkdir(parents=True)
    stale, fresh = entry.parent / "a.npz123.part", entry.parent / "b.npz456.part"
    stale.write_bytes(b"partial")
    fresh.write_bytes(b"partial")
    old = time.time() - 2 * cache.STALE_PART_S
    os.utime(stale, (old, old))
    cache.ensure_samples(entry, build)
    assert not stale.exists() and fresh.exists() and entry.exists()


def test_drop_report_is_logged_again_on_every_cache_hit(tmp_path, caplog):
    rows = scene()
    rows.loc[5, "Local_Y"] = np.inf
    entry, build = _entry(tmp_path, rows)
    cache.ensure_samples(entry, build)
    with caplog.at_level("WARNING", logger="safecast.data"):
        _, extra = cache.cached_samples(entry, build)
    assert extra["drops"]["dropped"] == {"NaN or inf in Local_Y": 1}
    assert "(cached): 1 of 2400 row(s) dropped (NaN or inf in Local_Y: 1)" in caplog.text


def test_entry_keeps_a_plausibility_summary(tmp_path):
    entry, build = _entry(tmp_path)
    cache.ensure_samples(entry, build)
    summary = cache.load(entry)[1]["plausibility"]
    assert summary["rows"] == 2400 and summary["samples"] > 0 and summary["frame_gaps"] == 0
    assert summary["speed_m_s"]["p50"] == pytest.approx(12.0, abs=0.01)
    assert summary["speed_m_s"]["max"] == pytest.approx(13.0, abs=0.01)
    assert summary["abs_accel_m_s2"]["max"] < 0.01 and summary["no_samples"] == {}


def test_a_cache_root_under_a_regular_file_is_named(tmp_path, monkeypatch):
    (tmp_path / "file").write_text("")
    for root in (tmp_path / "file", tmp_path / "file" / "sub"):
        monkeypatch.setenv("SAFECAST_CACHE", str(root))
        with pytest.raises(ConfigError, match=f"SAFECAST_CACHE.*{tmp_path / 'file'} is a file"):
            cache.entry_path(tmp_path / "rec.txt", "ngsim", {}, digest="0" * 64)
    monkeypatch.setenv("SAFECAST_CACHE", str(tmp_path / "cache"))
    assert cache_root() == tmp_path / "cache"
