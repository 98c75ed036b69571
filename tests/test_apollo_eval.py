"""ApolloScape challenge scoring: a hand-made result/ground-truth pair with a known answer, and
agreement with the in-framework WSADE on the same predictions."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from safecast.cli import main
from safecast.data.errors import DataFormatError
from safecast.evaluation.apolloscape import evaluate, frame_positions, read_considered, read_points
from tests.tiny_config import APOLLO, write_tiny_apollo_config


def _track(object_id, kind, frames, dx=0.0, dy=0.0, skip=()):
    """Rows (frame, object, type, x, y) of one object moving along x = k, y = 2k."""
    return [
        [f, object_id, kind, k + dx, 2.0 * k + dy] for k, f in enumerate(frames) if k not in skip
    ]


GT_BLOCKS = (range(100, 106), range(50, 56))
"""Ground-truth frames of the two blocks, the second's ids below the first's (file order)."""
RES_BLOCKS = (range(0, 6), range(6, 12))
"""The result's frames: paired with the ground truth's by position in the block."""


def _fixture(tmp_path: Path) -> tuple[Path, Path, Path]:
    """Two blocks with every rule at work; the expected scores are in ``EXPECTED``."""
    (g0, g1), (r0, r1) = GT_BLOCKS, RES_BLOCKS
    gt_rows = [
        _track(1, 1, g0),
        _track(2, 3, g0),
        _track(4, 5, g0),
        _track(6, 4, g0),
        _track(1, 1, g1),
        _track(2, 3, g1),
        _track(3, 4, g1, skip={5}),
        _track(5, 2, g1),
    ]
    result_rows = [
        _track(1, 1, r0, dx=1.0),  # vehicle, 1 m off
        _track(2, 3, r0, dx=0.5),  # pedestrian, 0.5 m off
        # 4 (type 5) and 6 (a bicycle: 6 points at 100 m) are never predicted
        _track(1, 1, r1, dx=2.0),  # vehicle, 2 m off
        _track(2, 3, r1, dx=50.0),  # not considered in block 1
        _track(3, 4, r1, dx=3.0, dy=4.0),  # bicycle 5 m off; absent at the block's last frame
        _track(5, 2, r1, skip={2}),  # big vehicle, exact but missing at its 3rd frame
    ]
    # rows of each frame consecutive, blocks in file order (the second block's ids are lower)
    gt = sorted((r for rows in gt_rows for r in rows), key=lambda r: (r[0] < 100, r[0], r[1]))
    result = sorted((r for rows in result_rows for r in rows), key=lambda r: (r[0], r[1]))
    paths = tmp_path / "gt.txt", tmp_path / "result.txt", tmp_path / "considered.txt"
    for path, rows in zip(paths[:2], (gt, result), strict=True):
        np.savetxt(path, np.array(rows), fmt=["%d", "%d", "%d", "%.4f", "%.4f"])
    paths[2].write_text("1 2 4 6 \n1 3 5\n")
    return paths


EXPECTED = {
    "ade_vehicle": (6 * 1 + 6 * 2 + 5 * 0 + 100) / 18,
    "fde_vehicle": (1 + 2 + 0) / 3,
    "ade_pedestrian": 0.5,
    "fde_pedestrian": 0.5,
    "ade_bicycle": (6 * 100 + 5 * 5) / 11,
    "fde_bicycle": 100.0,  # the bicycle absent at block 1's last frame has no final point
    "missing_points": 7,
    "scored_points": 18 + 6 + 11,
}


def test_challenge_rules_on_a_hand_made_fixture(tmp_path: Path) -> None:
    gt_path, result_path, considered_path = _fixture(tmp_path)
    considered = read_considered(considered_path)
    assert considered == [{1, 2, 4, 6}, {1, 3, 5}]
    scores = evaluate(read_points(gt_path), read_points(result_path), considered)
    for key, value in EXPECTED.items():
        assert scores[key] == pytest.approx(value), key
    weights = {"vehicle": 0.2, "pedestrian": 0.58, "bicycle": 0.22}
    for metric in ("ade", "fde"):
        expected = sum(w * EXPECTED[f"{metric}_{name}"] for name, w in weights.items())
        assert scores[f"ws{metric}"] == pytest.approx(expected)
    everyone = evaluate(read_points(gt_path), read_points(result_path))
    assert everyone["ade_pedestrian"] == pytest.approx((6 * 0.5 + 6 * 50) / 12)
    files = ["--gt", str(gt_path), "--result", str(result_path), "--objects", str(considered_path)]
    main(["evaluate-apolloscape", *files, "--json", str(tmp_path / "scores.json")])
    assert json.loads((tmp_path / "scores.json").read_text()) == pytest.approx(scores)


def test_an_absent_class_is_null_in_the_json(tmp_path: Path) -> None:
    gt_path, result_path, considered_path = _fixture(tmp_path)
    considered_path.write_text("1\n1\n")
    out = tmp_path / "scores.json"
    main(["evaluate-apolloscape", "--gt", str(gt_path), "--result", str(result_path),
          "--objects", str(considered_path), "--json", str(out)])  # fmt: skip
    text = out.read_text()
    assert "NaN" not in text
    loaded = json.loads(text)
    assert loaded["ade_pedestrian"] is None and loaded["wsade"] is None
    assert loaded["ade_vehicle"] == pytest.approx(1.5)


def test_json_path_under_a_file_is_named(tmp_path: Path, capsys) -> None:
    gt_path, result_path, _ = _fixture(tmp_path)
    (tmp_path / "file").write_text("")
    with pytest.raises(SystemExit):
        main(["evaluate-apolloscape", "--gt", str(gt_path), "--result", str(result_path),
              "--json", str(tmp_path / "file" / "scores.json")])  # fmt: skip
    assert "is a file, not a folder" in " ".join(capsys.readouterr().out.split())


def test_json_replaces_only_its_own_earlier_scores(tmp_path: Path, capsys) -> None:
    gt_path, result_path, considered_path = _fixture(tmp_path)
    files = ["--gt", str(gt_path), "--result", str(result_path), "--objects", str(considered_path)]
    checkpoint, broken = tmp_path / "run.ckpt", tmp_path / "broken.json"
    config = tmp_path / "config.json"
    checkpoint.write_bytes(b"PK\x03\x04 a checkpoint")
    broken.write_text('{"wsade": ')
    config.write_text('{"model": {"lr": 0.001}}')
    inputs = {path: path.read_bytes() for path in (gt_path, result_path, considered_path)}
    for path in inputs:
        with pytest.raises(SystemExit):
            main(["evaluate-apolloscape", *files, "--json", str(path)])
        assert f"--json {path} is {path}, an input of this command" in capsys.readouterr().out
    for path in (checkpoint, broken, config):
        with pytest.raises(SystemExit):
            main(["evaluate-apolloscape", *files, "--json", str(path)])
        text = " ".join(capsys.readouterr().out.split())
        assert f"--json {path} exists and is not an earlier scores JSON of this command" in text
    assert all(path.read_bytes() == data for path, data in inputs.items())
    assert checkpoint.read_bytes() == b"PK\x03\x04 a checkpoint"
    assert config.read_text() == '{"model": {"lr": 0.001}}'
    out = tmp_path / "scores.json"
    out.write_text('{"wsade": 9.0, "scored_points": 1}')
    main(["evaluate-apolloscape", *files, "--json", str(out)])  # an earlier score: replaced
    assert json.loads(out.read_text())["wsade"] != 9.0
    assert f"wrote {out}" in " ".join(capsys.readouterr().out.split())


def test_frame_blocks_follow_file_order_not_frame_ids() -> None:
    frames = np.array([30, 30, 31, 10, 10, 11, 12])
    assert frame_positions(frames).tolist() == [0, 0, 1, 2, 2, 3, 4]


def test_malformed_input_is_named(tmp_path: Path) -> None:
    (tmp_path / "bad.txt").write_text("1 2 3 4 5\n1 2 x 4 5\n")
    with pytest.raises(DataFormatError, match=r"bad\.txt, line 2: expected numbers"):
        read_points(tmp_path / "bad.txt")
    (tmp_path / "split.txt").write_text("1 2 3 4 5\n2 2 3 4 5\n1 3 3 4 5\n")
    with pytest.raises(DataFormatError, match=r"split\.txt, line 3: frame 1 again"):
        read_points(tmp_path / "split.txt")
    (tmp_path / "binary.txt").write_bytes(bytes(range(256)))
    with pytest.raises(DataFormatError, match="not a text file"):
        read_points(tmp_path / "binary.txt")
    (tmp_path / "empty.txt").write_text("\n")
    with pytest.raises(DataFormatError, match=r"empty\.txt: no lines"):
        read_considered(tmp_path / "empty.txt")
    (tmp_path / "ids.txt").write_text("1 2\n3 x\n")
    with pytest.raises(DataFormatError, match=r"ids\.txt, line 2: expected object ids"):
        read_considered(tmp_path / "ids.txt")
    gt_path, result_path, _ = _fixture(tmp_path)
    gt, result = read_points(gt_path), read_points(result_path)
    with pytest.raises(DataFormatError, match="not whole blocks of 6"):
        evaluate(gt, result[result[:, 0] < 5])
    first_block = evaluate(gt, result[result[:, 0] < 6], [{1, 2, 4, 6}, {1}])
    assert first_block["ade_vehicle"] == pytest.approx(1.0)  # block 1 of the gt is not scored
    with pytest.raises(DataFormatError, match="2 blocks of 6 frames, ground truth 1"):
        evaluate(gt[gt[:, 0] >= 100], result)
    with pytest.raises(DataFormatError, match="two predictions for object 1"):
        evaluate(gt, np.vstack([result[:1], result]))
    with pytest.raises(DataFormatError, match="1 lines, expected one per block of result: 2"):
        evaluate(gt, result, [{1}])


def _joined(paths: list[Path]) -> np.ndarray:
    """The rows of several recordings' files as one sequence of blocks (frames offset apart)."""
    parts = [read_points(p) for p in paths]
    for k, part in enumerate(parts):
        part[:, 0] += 10**6 * k
    return np.vstack(parts)


@pytest.mark.slow
@pytest.mark.skipif(not APOLLO.is_dir(), reason=f"shared ApolloScape files not found at {APOLLO}")
def test_official_scores_equal_the_framework_wsade(tmp_path: Path) -> None:
    from safecast.training.cli import lightning_cli

    config = write_tiny_apollo_config(tmp_path, tmp_path / "cache")
    main(["fit", "--config", str(config)])
    ckpt = str(next((tmp_path / "out" / "checkpoints").glob("last*.ckpt")))
    data = ["--config", str(config), "--data.init_args.stride", "6"]
    out = tmp_path / "pred"
    main([
        "predict", *data, "--ckpt_path", ckpt,
        "--trainer.callbacks+=safecast.training.prediction.PredictionWriter",
        f"--trainer.callbacks.output_dir={out}", "--trainer.callbacks.apolloscape=true",
    ])  # fmt: skip
    cli = lightning_cli(data, run=False)
    metrics = cli.trainer.test(cli.model, datamodule=cli.datamodule, ckpt_path=ckpt)[0]
    gts = sorted((out / "apolloscape").glob("*_gt.txt"))
    results = [p.with_name(p.name.replace("_gt.txt", "_result.txt")) for p in gts]
    considered = [
        block
        for p in gts
        for block in read_considered(p.with_name(p.name.replace("_gt.txt", "_considered.txt")))
    ]
    scores = evaluate(_joined(gts), _joined(results), considered)
    assert scores["missing_points"] == 0
    assert scores == evaluate(_joined(gts), _joined(results))  # every gt object is considered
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
        "--trainer.callbacks+=safecast.training.prediction.PredictionWriter",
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
    starts = np.unique(scored[:, 0])
    considered = [set(scored[scored[:, 0] == t, 1].astype(int).tolist()) for t in starts]
    scores = evaluate(truth, result, considered)
    assert scores["missing_points"] == 0 and 0 < scores["wsade"] < 10


def test_a_considered_file_of_another_block_count_is_refused(tmp_path: Path, capsys) -> None:
    gt_path, result_path, considered_path = _fixture(tmp_path)
    considered_path.write_text("1 2 4 6\n1 3 5\n" * 2)  # 4 lines for 2 blocks
    with pytest.raises(SystemExit) as stop:
        main(["evaluate-apolloscape", "--gt", str(gt_path), "--result", str(result_path),
              "--objects", str(considered_path)])  # fmt: skip
    assert stop.value.code == 2
    text = " ".join(capsys.readouterr().out.split())
    assert f"error: {considered_path}: 4 lines, expected one per block of {gt_path}: 2" in text


def test_a_ground_truth_without_a_scored_object_is_refused(tmp_path: Path) -> None:
    gt_path, result_path, _ = _fixture(tmp_path)
    gt, result = read_points(gt_path), read_points(result_path)
    gt[:, 2] = 5  # "others" only
    with pytest.raises(DataFormatError, match="no object of a scored type"):
        evaluate(gt, result)
    with pytest.raises(DataFormatError, match="no object of types 1-4 to score"):
        evaluate(read_points(gt_path), result, [{4}, {4}])  # only the type-5 object considered
