"""ApolloScape challenge scoring: a hand-made result/ground-truth pair with a known answer, and
agreement with the in-framework WSADE on the same predictions."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from safecast.apollo_eval import evaluate, read_object_ids, read_points, write_result
from safecast.cli import main
from safecast.data.errors import DataFormatError
from tests.tiny_config import APOLLO, write_tiny_apollo_config


def _track(object_id: int, kind: int, frames: range, dx: float = 0.0, dy: float = 0.0):
    return [[f, object_id, kind, k + dx, 2.0 * k + dy] for k, f in enumerate(frames)]


def _pair(tmp_path: Path) -> tuple[Path, Path]:
    gt_frames, res_frames = range(7, 13), range(1, 7)  # paired by position in the block
    gt = (
        _track(1, 1, gt_frames) + _track(2, 3, gt_frames) + _track(3, 4, gt_frames)
        + _track(4, 5, gt_frames) + _track(5, 2, gt_frames)
    )  # fmt: skip
    result = (
        _track(1, 1, res_frames, dx=1.0)  # vehicle: 1 m off everywhere
        + _track(2, 3, res_frames)[:4]  # pedestrian: exact, but its last two frames missing
        + _track(3, 4, res_frames, dx=3.0, dy=4.0)  # bicycle: 5 m off
    )  # type 4 (others) and vehicle 5 are never predicted
    write_result(tmp_path / "gt.txt", np.array(gt, float))
    write_result(tmp_path / "result.txt", np.array(result, float))
    return tmp_path / "gt.txt", tmp_path / "result.txt"


def test_challenge_rules_on_a_hand_made_pair(tmp_path: Path) -> None:
    gt_path, result_path = _pair(tmp_path)
    gt, result = read_points(gt_path), read_points(result_path)
    scores = evaluate(gt, result, objects={1, 2, 3})
    assert scores["ade_vehicle"] == pytest.approx(1.0)
    assert scores["ade_pedestrian"] == pytest.approx(200.0 / 6)  # two points at 100 m
    assert scores["fde_pedestrian"] == pytest.approx(100.0)
    assert scores["ade_bicycle"] == pytest.approx(5.0) and scores["fde_bicycle"] == 5.0
    assert scores["wsade"] == pytest.approx(0.2 * 1 + 0.58 * 200 / 6 + 0.22 * 5)
    assert scores["wsfde"] == pytest.approx(0.2 * 1 + 0.58 * 100 + 0.22 * 5)
    everyone = evaluate(gt, result)  # vehicle 5 is scored now, and missing; type 5 never is
    assert everyone["ade_vehicle"] == pytest.approx((6 * 1.0 + 6 * 100.0) / 12)
    assert everyone["missing_points"] == 2 + 6
    (tmp_path / "ids.txt").write_text("1\n2\n3\n")
    files = [
        "--gt",
        str(gt_path),
        "--result",
        str(result_path),
        "--objects",
        str(tmp_path / "ids.txt"),
    ]
    main(["evaluate-apolloscape", *files, "--json", str(tmp_path / "scores.json")])
    assert json.loads((tmp_path / "scores.json").read_text()) == pytest.approx(scores)


def test_objects_file_and_malformed_input(tmp_path: Path) -> None:
    (tmp_path / "ids.txt").write_text("1\n3\n")
    assert read_object_ids(tmp_path / "ids.txt") == {1, 3}
    (tmp_path / "test.txt").write_text("1 7 3 0 0 0 1 1 1 0\n2 9 1 0 0 0 1 1 1 0\n")
    assert read_object_ids(tmp_path / "test.txt") == {7, 9}
    (tmp_path / "bad.txt").write_text("1 2 3 4 5\n1 2 x 4 5\n")
    with pytest.raises(DataFormatError, match=r"bad\.txt, line 2: expected numbers"):
        read_points(tmp_path / "bad.txt")
    gt_path, result_path = _pair(tmp_path)
    short = read_points(result_path)
    with pytest.raises(DataFormatError, match="not whole blocks of 6"):
        evaluate(read_points(gt_path), short[short[:, 0] < 6])
    with pytest.raises(DataFormatError, match="two predictions for object 1"):
        evaluate(read_points(gt_path), np.vstack([short, short[:1]]))


def _joined(paths: list[Path]) -> np.ndarray:
    """The rows of several recordings' files as one sequence of blocks (frames offset apart)."""
    parts = [read_points(p) for p in paths]
    for k, part in enumerate(parts):
        part[:, 0] += 10**6 * k
    return np.vstack(parts)


@pytest.mark.skipif(not APOLLO.is_dir(), reason=f"shared ApolloScape files not found at {APOLLO}")
def test_official_scores_equal_the_framework_wsade(tmp_path: Path) -> None:
    from safecast.trainer_cli import lightning_cli

    config = write_tiny_apollo_config(tmp_path, tmp_path / "cache")
    main(["fit", "--config", str(config)])
    ckpt = str(next((tmp_path / "out" / "checkpoints").glob("last*.ckpt")))
    data = ["--config", str(config), "--data.init_args.stride", "6"]
    out = tmp_path / "pred"
    main([
        "predict", *data, "--ckpt_path", ckpt,
        "--trainer.callbacks+=safecast.prediction.PredictionWriter",
        f"--trainer.callbacks.output_dir={out}", "--trainer.callbacks.apolloscape=true",
    ])  # fmt: skip
    cli = lightning_cli(data, run=False)
    metrics = cli.trainer.test(cli.model, datamodule=cli.datamodule, ckpt_path=ckpt)[0]
    gts = sorted((out / "apolloscape").glob("*_gt.txt"))
    results = [p.with_name(p.name.replace("_gt.txt", "_result.txt")) for p in gts]
    scores = evaluate(_joined(gts), _joined(results))
    assert scores["missing_points"] == 0
    assert scores["wsade"] == pytest.approx(metrics["test/wsade"], abs=1e-3)
    assert scores["wsfde"] == pytest.approx(metrics["test/wsfde"], abs=1e-3)
    _history_only_input_gives_a_result_for_every_considered_object(tmp_path, config, ckpt)


def _history_only_input_gives_a_result_for_every_considered_object(
    tmp_path: Path, config: Path, ckpt: str
) -> None:
    """A ``prediction_test.txt``-style input (the first 6 frames of every 12-frame block of a
    shared file): ``predict`` with ``history_only`` writes 6 points for every object of types 1-4
    in each sequence's last frame, at the 6 frames after it, scored against the cut futures."""
    source = sorted(APOLLO.glob("*.txt"))[0]
    rows = np.loadtxt(source)
    frames = rows[:, 0].astype(int) - int(rows[:, 0].min())
    history, future = rows[frames % 12 < 6], rows[frames % 12 >= 6]
    (tmp_path / "challenge").mkdir()
    test_file = tmp_path / "challenge" / "prediction_test.txt"
    np.savetxt(test_file, history, fmt=["%d"] * 3 + ["%.3f"] * 7)
    out = tmp_path / "challenge_pred"
    main([
        "predict", "--config", str(config), "--ckpt_path", ckpt,
        f"--data.init_args.paths=[{test_file.parent}]", "--data.init_args.history_only=true",
        "--trainer.callbacks+=safecast.prediction.PredictionWriter",
        f"--trainer.callbacks.output_dir={out}", "--trainer.callbacks.apolloscape=true",
    ])  # fmt: skip
    result = read_points(out / "apolloscape" / "prediction_test_result.txt")
    h_frames = history[:, 0].astype(int)
    last = np.setdiff1d(h_frames, h_frames - 1)
    considered = history[np.isin(h_frames, last) & np.isin(history[:, 2], [1, 2, 3, 4])]
    assert len(result) == 6 * len(considered) > 0
    for t, obj in considered[:, :2].astype(int):
        mine = result[result[:, 1] == obj]
        assert np.isin(np.arange(t + 1, t + 7), mine[:, 0]).all()
    scored = considered[np.isin(considered[:, 0] + 6, future[:, 0])]  # the file's last one ends
    wanted = {(t + k, obj) for t, obj in scored[:, :2].astype(int) for k in range(1, 7)}
    truth = future[[(int(f), int(o)) in wanted for f, o in future[:, :2]]][:, :5]
    result = result[np.isin(result[:, 0], truth[:, 0])]
    scores = evaluate(truth, result, objects=scored[:, 1].astype(int))
    assert scores["missing_points"] == 0 and 0 < scores["wsade"] < 10
