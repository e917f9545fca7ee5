"""Small things a new user hit (issue 13 item 10): which file an error blames, one error prefix, the colours of
one lane in two pictures, the note on parallelism the cache build owes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lanebench.cli import main


def test_empty_tusimple_ground_truth_blames_the_ground_truth(tmp_path, capsys):
    gt, pred = tmp_path / "gt.json", tmp_path / "pred.json"
    gt.write_text("", encoding="utf-8")
    pred.write_text(json.dumps({"raw_file": "a.jpg", "lanes": [], "run_time": 1}) + "\n", encoding="utf-8")
    for p in (pred, gt):  # with predictions (lane.py blames them) and without (lane.py divides by zero)
        assert main(["evaluate", "tusimple", "--gt", str(gt), "--pred", str(p)]) == 1
        err = capsys.readouterr().err
        assert err.startswith(f"lanebench evaluate tusimple: error: {gt}: the ground-truth file holds no labels")
        assert err.count("\n") == 1


@pytest.mark.parametrize(("argv", "prefix"), [
    (["cache", "verify", "{missing}"], "lanebench cache verify: error: "),
    (["cache", "build", "{missing}", "--geometry", "laneaf-culane", "--out", "{out}"],
     "lanebench cache build: error: "),
    (["info", "{missing}"], "lanebench info: error: "),
])
def test_errors_name_the_full_command(tmp_path, capsys, argv, prefix):
    words = [w.format(missing=tmp_path / "nope", out=tmp_path / "out") for w in argv]
    assert main(words) == 1
    err = capsys.readouterr().err
    assert err.startswith(prefix) and err.count("\n") == 1


def test_one_lane_one_colour_in_predicted_and_target_fields():
    pictures = pytest.importorskip("lanebench.app.pictures")
    pytest.importorskip("matplotlib")
    h, w = 24, 60
    fg = np.zeros((h, w), bool)
    target = np.zeros((h, w), np.intp)
    for k, x in enumerate((10, 30, 50), start=1):
        fg[:, x - 1:x + 2] = True
        target[:, x - 1:x + 2] = k
    predicted = np.select([target == 1, target == 2, target == 3], [3, 1, 2], 0)  # the decoder's own order
    haf = np.zeros((h, w), np.float32)
    vaf = np.zeros((h, w, 2), np.float32)
    a = pictures.fields_picture(fg, haf, vaf, instance=target, title="Target", dpi=40)
    b = pictures.fields_picture(fg, haf, vaf, instance=predicted, title="Target", dpi=40)
    assert np.array_equal(a.image, b.image)
    colours = pictures.lane_palette(target)[1:]
    assert len({tuple(c) for c in colours}) == 3  # three lanes, three colours


def test_cache_build_says_when_workers_get_no_shard(tmp_path, capsys):
    from lanebench.commands.cache import _parallelism_note

    assert main(["synth", "culane", str(tmp_path / "d"), "--frames", "42", "--seed", "0"]) == 0
    assert main(["convert", "culane", "--root", str(tmp_path / "d"), "--split", "val",
                 "--out", str(tmp_path / "val.jsonl")]) == 0
    capsys.readouterr()
    assert main(["cache", "build", str(tmp_path / "val.jsonl"), "--geometry", "laneaf-culane", "--root",
                 str(tmp_path / "d"), "--out", str(tmp_path / "cache"), "--workers", "2", "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "note: --workers 2 but only 1 shard to build" in err and "--shard-size" in err
    assert _parallelism_note(4, 4, 1000) is None and _parallelism_note(1, 1, 10) is None
    assert "into 3 shards" in _parallelism_note(3, 2, 90)
