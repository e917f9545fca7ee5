"""Issue 11: one regression test per failure the reliability battery found (the numbers are the issue's items).

Items 9 and 10 for the cache (a planted shard link, a flipped byte) are in test_cache.py; the output writer itself
(atomic, links, disk full) in test_outputs.py; the fuzz test over every entry point in test_fuzz_cli.py.
"""

from __future__ import annotations

import errno
import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lanebench.cli import main
from lanebench.errors import LaneFormatError
from lanebench.frame import Frame

H_SAMPLES = list(range(160, 720, 10))


def run_cli(argv, capsys) -> tuple[int, str, str]:
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as exc:
        rc = exc.code if isinstance(exc.code, int) else 1
    out, err = capsys.readouterr()
    return rc, out, err


def one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err and lines, err
    return lines[-1]


def tusimple_files(folder: Path, n: int = 2) -> tuple[Path, Path]:
    gt, pred = [], []
    for i in range(n):
        lanes = [[int(x) for x in np.linspace(300 + 250 * k, 500 + 150 * k, len(H_SAMPLES))] for k in range(3)]
        raw = f"clips/0/{i}/20.jpg"
        gt.append(json.dumps({"lanes": lanes, "h_samples": H_SAMPLES, "raw_file": raw}))
        pred.append(json.dumps({"lanes": lanes, "raw_file": raw, "run_time": 10}))
    (folder / "gt.json").write_text("\n".join(gt) + "\n", encoding="utf-8")
    (folder / "pred.json").write_text("\n".join(pred) + "\n", encoding="utf-8")
    return folder / "gt.json", folder / "pred.json"


def culane_files(folder: Path, pred_line: str | None = None) -> tuple[Path, Path, Path]:
    gt, pred = folder / "gt", folder / "pred"
    lane = " ".join(f"{600 + 3 * k} {590 - 10 * k}" for k in range(20))
    for d in (gt, pred):
        (d / "d").mkdir(parents=True)
    (gt / "d/1.lines.txt").write_text(lane + "\n", encoding="utf-8")
    (pred / "d/1.lines.txt").write_text((pred_line if pred_line is not None else lane) + "\n", encoding="utf-8")
    (folder / "test.txt").write_text("/d/1.jpg\n", encoding="utf-8")
    return gt, pred, folder / "test.txt"


# ------------------------------------------------------------------------------------------------ 1: GEOS segfault
@pytest.mark.parametrize("bad", ["nan", "inf", "-inf"])
def test_1_continuous_scorer_refuses_non_finite_points_at_their_line_instead_of_crashing(tmp_path, bad):
    gt, pred, lst = culane_files(tmp_path, f"{bad} 590 {bad} 580 {bad} 570")
    # a subprocess: before the fix GEOS killed the process with SIGSEGV (rc 139 / -11)
    proc = subprocess.run([sys.executable, "-m", "lanebench", "evaluate", "culane", "--gt", gt, "--pred", pred,
                           "--list", lst, "--impl", "continuous"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    line = one_error_line(proc.stderr)
    assert f"{pred / 'd/1.lines.txt'}:1: a NaN or infinite coordinate" in line


def test_1_lane_shapes_never_hands_non_finite_coordinates_to_geos():
    from lanebench.evaluators.culane_continuous import lane_shapes

    with pytest.raises(ValueError, match="NaN or infinite"):
        lane_shapes([np.array([[np.nan, 590.0], [np.nan, 580.0]])])


# ------------------------------------------------------------------------------------------------ 4: deep nesting
def test_4_deeply_nested_tusimple_line_is_one_error_line(tmp_path, capsys):
    gt, _ = tusimple_files(tmp_path)
    gt.write_text(gt.read_text(encoding="utf-8") + "[" * 200_000 + "\n", encoding="utf-8")
    rc, _, err = run_cli(["convert", "tusimple", "--root", tmp_path, "--list", "gt.json", "--out",
                          tmp_path / "i.jsonl", "--no-progress"], capsys)
    assert rc == 1
    assert one_error_line(err) == f"lanebench convert: error: {gt}:3: JSON nested too deeply"
    assert not (tmp_path / "i.jsonl").exists()


def test_4_deeply_nested_llamas_label_and_index_line_are_errors(tmp_path):
    from lanebench.converters import llamas
    from lanebench.index import IndexHeader, iter_index, write_index

    label = tmp_path / "labels/valid/seq/1.json"
    label.parent.mkdir(parents=True)
    label.write_text("[" * 200_000, encoding="utf-8")
    with pytest.raises(LaneFormatError, match="JSON nested too deeply"):
        llamas.read_label(label)
    index = tmp_path / "i.jsonl"
    write_index(index, IndexHeader("culane", None, "1", None), [])
    index.write_text(index.read_text(encoding="utf-8") + "[" * 200_000 + "\n", encoding="utf-8")
    with pytest.raises(LaneFormatError, match=r"i\.jsonl:2: JSON nested too deeply"):
        list(iter_index(index))


# ------------------------------------------------------------------------------------------------ 5: unrunnable options
@pytest.mark.parametrize("option, message", [
    (["--width", "100000"], "--width 100000: at most the canvas's longer side (1640 px)"),
    (["--width", "0"], "--width 0: must be at least 1 pixel"),
    (["--size", "0x590"], "--size 0x590: each side must be from 1 to 65536 pixels"),
    (["--size", "100000x590"], "--size 100000x590: each side must be from 1 to 65536 pixels"),
    (["--iou", "0.5:0.95:0.0000001"], "thresholds, at most 1000"),
])
def test_5_culane_options_that_cannot_run_are_one_usage_error(tmp_path, capsys, option, message):
    gt, pred, lst = culane_files(tmp_path)
    rc, _, err = run_cli(["evaluate", "culane", "--gt", gt, "--pred", pred, "--list", lst, *option], capsys)
    assert rc == 2 and message in one_error_line(err)


def test_5_llamas_width_is_bounded_too(tmp_path, capsys):
    rc, _, err = run_cli(["evaluate", "llamas", "--gt", tmp_path, "--pred", tmp_path, "--width", "100000"], capsys)
    assert rc == 2 and "--width 100000: at most 4096 px" in one_error_line(err)


# ------------------------------------------------------------------------------------------------ 6: not UTF-8
def test_6_non_utf8_tusimple_and_llamas_files_name_the_file_and_line(tmp_path, capsys):
    gt, pred = tusimple_files(tmp_path)
    data = gt.read_bytes().split(b"\n")
    data[1] = data[1][:20] + b"\xff\xfe" + data[1][20:]
    gt.write_bytes(b"\n".join(data))
    rc, _, err = run_cli(["evaluate", "tusimple", "--gt", gt, "--pred", pred], capsys)
    assert rc == 1 and f"{gt}:2: not UTF-8 text (byte 0xff at column 21" in one_error_line(err)
    rc, _, err = run_cli(["convert", "tusimple", "--root", tmp_path, "--list", "gt.json", "--out",
                          tmp_path / "i.jsonl", "--no-progress"], capsys)
    assert rc == 1 and f"{gt}:2: not UTF-8 text" in one_error_line(err)
    gt2, pred2 = tusimple_files(tmp_path)
    pred2.write_bytes(b"\x80" + pred2.read_bytes())
    rc, _, err = run_cli(["evaluate", "tusimple", "--gt", gt2, "--pred", pred2], capsys)
    assert rc == 1 and f"{pred2}:1: Fail to load json file of the prediction. [not UTF-8 text" in one_error_line(err)

    from lanebench.converters import llamas

    label = tmp_path / "labels/valid/seq/1.json"
    label.parent.mkdir(parents=True)
    label.write_bytes(b'{"lanes": [], "image_name": "\xe9"}')
    with pytest.raises(LaneFormatError, match=r"1\.json:1: not UTF-8 text \(byte 0xe9"):
        llamas.read_label(label)
    lines = tmp_path / "pred/seq/1.lines.txt"
    lines.parent.mkdir(parents=True)
    lines.write_bytes(b"1 2 3 4\n\xc3\x28 5\n")
    with pytest.raises(LaneFormatError, match=r"1\.lines\.txt:2: not UTF-8 text"):
        llamas.read_lines_txt(lines)


def test_6_utf16_culane_list_is_read_as_the_cpp_reads_it_or_named(tmp_path, capsys):
    """Found by the long fuzz run: a UTF-16 list puts NUL bytes into the names ('embedded null byte')."""
    gt, pred, lst = culane_files(tmp_path)
    lst.write_bytes("/d/1.jpg\n".encode("utf-16"))
    rc, out, err = run_cli(["evaluate", "culane", "--gt", gt, "--pred", pred, "--list", lst], capsys)
    assert rc == 0 and "2 of 2 annotation files" in err  # ifstream(c_str()): the names end at the NUL: no files
    rc, _, err = run_cli(["evaluate", "culane", "--gt", gt, "--pred", pred, "--list", lst, "--impl", "laneatt"],
                         capsys)
    assert rc == 1 and str(lst) in one_error_line(err)
    (tmp_path / "list").mkdir()
    (tmp_path / "list/test.txt").write_bytes(b"/d/1\x00x.jpg\n")
    rc, _, err = run_cli(["convert", "culane", "--root", tmp_path, "--list", "list/test.txt", "--out",
                          tmp_path / "i.jsonl", "--no-progress"], capsys)
    assert rc == 1 and one_error_line(err).endswith(f"{tmp_path / 'list/test.txt'}:1: a NUL byte in the row: not a "
                                                    "list of file names")


# ------------------------------------------------------------------------------------------------ 7: not a checkpoint
class _Payload:
    def __reduce__(self):
        return (os.system, ("touch pwned_by_pickle",))


def _bad_checkpoints(folder: Path) -> dict[str, Path]:
    import torch

    good = folder / "good.pt"
    torch.save({"model": {"w": torch.zeros(64, 64)}}, good)
    files = {"empty": b"", "random": os.urandom(4096), "truncated": good.read_bytes()[:2000],
             "pickle": pickle.dumps(_Payload()), "text": b"not a checkpoint\n"}
    out = {}
    for name, data in files.items():
        (folder / f"{name}.pt").write_bytes(data)
        out[name] = folder / f"{name}.pt"
    return out


def test_7_files_that_are_not_checkpoints_are_one_line_for_predict_and_show(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for name, path in _bad_checkpoints(tmp_path).items():
        for argv in (["predict", "--checkpoint", path, "--dataset", "culane", "--root", tmp_path, "--list",
                      tmp_path / "none.txt", "--out", tmp_path / "pred"],
                     ["show", "fields", "--checkpoint", path, "--root", tmp_path, "--image", "x.jpg", "--out",
                      tmp_path / "x.png"]):
            rc, _, err = run_cli(argv, capsys)
            line = one_error_line(err)
            assert rc in (1, 2) and f"{path}: not a lanebench or LaneAF checkpoint" in line, (name, err)
            assert "weights_only" not in err, (name, err)
    assert not (tmp_path / "pwned_by_pickle").exists()


def test_7_train_resume_reads_last_pt_through_the_same_check(tmp_path):
    from lanebench.baselines.laneaf.trainer import TrainResult

    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints/last.pt").write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(LaneFormatError, match=r"last\.pt: not a lanebench or LaneAF checkpoint"):
        TrainResult.from_run_dir(tmp_path)


# ------------------------------------------------------------------------------------------------ 8: path traversal
def test_8_llamas_writers_refuse_dotdot_and_absolute_components(tmp_path):
    from lanebench.converters import llamas

    out = tmp_path / "out"
    out.mkdir()
    for image in ("color_images/valid/seq/../evil_color_rect.png", "color_images/valid/../../evil_color_rect.png",
                  "color_images/valid/seq/x_color_rect.png/../../../../evil_color_rect.png"):
        frame = Frame(image, (717, 1276), [])
        with pytest.raises(LaneFormatError, match="leaves the output folder"):
            llamas.write_predictions([frame], out)
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["out"]


def test_8_tusimple_writer_refuses_a_label_file_that_leaves_the_folder(tmp_path):
    from lanebench.converters import tusimple

    frame = Frame("clips/0/1/20.jpg", (720, 1280), [], attrs={"label_file": "../evil.json",
                                                              "h_samples": H_SAMPLES})
    with pytest.raises(LaneFormatError, match="leaves the output folder"):
        tusimple.write_dataset([frame], tmp_path / "out")
    assert not (tmp_path / "evil.json").exists()


# ------------------------------------------------------------------------------------------------ 9: symlinks
def test_9_evaluate_json_through_a_link_replaces_the_link_not_its_target(tmp_path, capsys):
    gt, pred = tusimple_files(tmp_path)
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n", encoding="utf-8")
    for option in ("--json", "--csv", "--per-frame"):
        link = tmp_path / f"out{option}"
        link.symlink_to(victim)
        rc, _, _ = run_cli(["evaluate", "tusimple", "--gt", gt, "--pred", pred, option, link], capsys)
        assert rc == 0 and not link.is_symlink() and link.stat().st_size > 0
    assert victim.read_text(encoding="utf-8") == "precious\n"


def test_9_predictions_are_not_written_through_a_planted_folder_link(tmp_path):
    from lanebench.converters import culane
    from lanebench.outputs import OutputError

    outside = tmp_path / "outside"
    outside.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    (out / "driver_1").symlink_to(outside, target_is_directory=True)
    with pytest.raises(OutputError, match="symbolic link"):
        culane.write_predictions([Frame("driver_1/a.MP4/00000.jpg", (590, 1640), [])], out)
    assert list(outside.iterdir()) == []


# ------------------------------------------------------------------------------------------------ 11: disk full
@pytest.fixture
def disk_full(monkeypatch):
    """Every fsync of an output fails with ENOSPC, as on a full file system (the data do not reach the disk)."""
    import lanebench.outputs as outputs

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(outputs.os, "fsync", full)


def _temps(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.name.endswith(".tmp")]


def test_11_evaluate_on_a_full_disk_leaves_no_empty_report(tmp_path, capsys, disk_full):
    gt, pred = tusimple_files(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    for option, name in (("--csv", "res.csv"), ("--json", "res.json"), ("--per-frame", "f.jsonl")):
        rc, _, err = run_cli(["evaluate", "tusimple", "--gt", gt, "--pred", pred, option, out / name], capsys)
        assert rc == 1
        assert one_error_line(err).endswith(f"error: {out / name}: cannot write: disk full (no space left on device)")
    assert list(out.iterdir()) == []


def test_11_convert_and_cache_build_on_a_full_disk(tmp_path, capsys, disk_full):
    gt, _ = tusimple_files(tmp_path)
    rc, _, err = run_cli(["convert", "tusimple", "--root", tmp_path, "--list", "gt.json", "--out",
                          tmp_path / "i.jsonl", "--no-progress"], capsys)
    assert rc == 1 and "i.jsonl: cannot write: disk full" in one_error_line(err)
    assert not (tmp_path / "i.jsonl").exists() and not _temps(tmp_path)


def test_11_predictions_and_checkpoints_on_a_full_disk_leave_nothing(tmp_path, disk_full):
    import torch

    from lanebench.baselines.laneaf.trainer import _atomic_torch_save
    from lanebench.converters import culane
    from lanebench.outputs import OutputError

    with pytest.raises(OutputError, match="disk full"):
        culane.write_predictions([Frame("driver_1/a.MP4/00000.jpg", (590, 1640), [[(1, 2), (3, 4)]])],
                                 tmp_path / "pred")
    assert not list((tmp_path / "pred").rglob("*.lines.txt")), "an empty .lines.txt reads as 'no lanes'"
    (tmp_path / "checkpoints").mkdir()
    last = tmp_path / "checkpoints/last.pt"
    with pytest.raises(OutputError, match=r"last\.pt: cannot write: disk full"):
        _atomic_torch_save({"w": torch.zeros(3)}, last)
    assert list((tmp_path / "checkpoints").iterdir()) == [], "no last.pt, no last.pt.tmp"
    assert not _temps(tmp_path)


def test_11_cache_build_on_a_full_disk(tmp_path, capsys, disk_full):
    import cv2

    from lanebench.index import IndexHeader, write_index

    (tmp_path / "imgs").mkdir()
    cv2.imwrite(str(tmp_path / "imgs/0.png"), np.zeros((32, 64, 3), np.uint8))
    import lanebench.outputs as outputs

    # the index is written before the disk fills up
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(outputs.os, "fsync", lambda fd: None)
        write_index(tmp_path / "i.jsonl", IndexHeader("culane", None, "1", str(tmp_path)),
                    [Frame("imgs/0.png", (32, 64), [[(10, 31), (30, 2)]])])
    (tmp_path / "g.json").write_text(json.dumps({"name": "tiny", "image_size": [32, 64], "crop_top": 0,
                                                 "resize_to": None}), encoding="utf-8")
    rc, _, err = run_cli(["cache", "build", tmp_path / "i.jsonl", "--geometry", tmp_path / "g.json", "--out",
                          tmp_path / "cache", "--no-progress"], capsys)
    assert rc == 1 and ": cannot write: disk full (no space left on device)" in one_error_line(err)
    assert str(tmp_path / "cache") in one_error_line(err)
    assert not _temps(tmp_path / "cache")


# ------------------------------------------------------------------------------------------------ 12: shared options
@pytest.mark.parametrize("option, message", [(["--iou", "1.5"], "--iou 1.5: an IoU threshold must be in (0, 1]"),
                                             (["--iou", "0"], "--iou 0: an IoU threshold must be in (0, 1]"),
                                             (["--workers", "0"], "--workers 0: must be at least 1")])
def test_12_shared_options_are_refused_alike_by_every_benchmark(tmp_path, capsys, option, message):
    gt, pred, lst = culane_files(tmp_path)
    culane_rc, _, culane_err = run_cli(["evaluate", "culane", "--gt", gt, "--pred", pred, "--list", lst, *option],
                                       capsys)
    llamas_rc, _, llamas_err = run_cli(["evaluate", "llamas", "--gt", gt, "--pred", pred, *option], capsys)
    assert (culane_rc, llamas_rc) == (2, 2)
    assert one_error_line(culane_err).endswith(message) and one_error_line(llamas_err).endswith(message)


# ------------------------------------------------------------------------------------------------ 13: absurdities
def test_13_duplicate_raw_file_is_scored_as_lane_py_with_a_warning_in_json(tmp_path, capsys):
    gt, pred = tusimple_files(tmp_path, 3)
    lines = pred.read_text(encoding="utf-8").splitlines()
    pred.write_text("\n".join([lines[0], lines[0], lines[2]]) + "\n", encoding="utf-8")  # frame 1 twice, 2 missing
    gt_lines = gt.read_text(encoding="utf-8").splitlines()
    gt.write_text("\n".join([gt_lines[0], gt_lines[0], gt_lines[2]]) + "\n", encoding="utf-8")
    rc, out, err = run_cli(["evaluate", "tusimple", "--gt", gt, "--pred", pred, "--json", tmp_path / "r.json"],
                           capsys)
    assert rc == 0
    doc = json.loads((tmp_path / "r.json").read_text(encoding="utf-8"))
    assert doc["metrics"]["Accuracy"] == pytest.approx(1.5)  # lane.py: 3 lines scored, 2 distinct images
    assert any("clips/0/0/20.jpg" in w and "more than one prediction line" in w for w in doc["warnings"])
    assert any("more than one ground-truth line" in w for w in doc["warnings"])
    assert all(w in err for w in doc["warnings"])


def test_13_true_as_a_coordinate_is_scored_as_lane_py_and_said(tmp_path, capsys):
    gt, pred = tusimple_files(tmp_path)
    rec = json.loads(pred.read_text(encoding="utf-8").splitlines()[0])
    rec["lanes"][0][0] = True
    pred.write_text(json.dumps(rec) + "\n" + pred.read_text(encoding="utf-8").splitlines()[1] + "\n",
                    encoding="utf-8")
    rc, _, err = run_cli(["evaluate", "tusimple", "--gt", gt, "--pred", pred], capsys)
    assert rc == 0 and f"{pred}: warning: true/false used as a lane coordinate on line(s) 1" in err
    rc, _, err = run_cli(["convert", "tusimple", "--root", tmp_path, "--list", "pred.json", "--out",
                          tmp_path / "i.jsonl", "--no-progress"], capsys)
    assert rc == 1 and f"{pred}:1:" in one_error_line(err)


def test_13_convert_refuses_or_skips_a_duplicated_frame(tmp_path, capsys):
    gt, _ = tusimple_files(tmp_path)
    first = gt.read_text(encoding="utf-8").splitlines()[0]
    gt.write_text(gt.read_text(encoding="utf-8") + first + "\n", encoding="utf-8")
    argv = ["convert", "tusimple", "--root", tmp_path, "--list", "gt.json", "--out", tmp_path / "i.jsonl",
            "--no-progress"]
    rc, _, err = run_cli(argv, capsys)
    assert rc == 1 and f"{gt}: image 'clips/0/0/20.jpg' appears a second time" in one_error_line(err)
    rc, out, _ = run_cli([*argv, "--on-error", "skip"], capsys)
    assert rc == 0 and "wrote 2 frames" in out and "1 x image listed twice" in out
    # the same rule from Python: lanebench.read refuses the duplicate, or skips and records it
    import lanebench
    from lanebench.errors import SkipLog

    with pytest.raises(LaneFormatError, match="image 'clips/0/0/20.jpg' appears a second time"):
        lanebench.read("tusimple", tmp_path, list_path="gt.json")
    log = SkipLog()
    frames = lanebench.read("tusimple", tmp_path, list_path="gt.json", on_error="skip", log=log)
    assert [f.image_path for f in frames] == ["clips/0/0/20.jpg", "clips/0/1/20.jpg"] and len(log.errors) == 1


def test_13_culane_float32_overflow_gives_no_raw_runtime_warning(tmp_path, capsys):
    gt, pred, lst = culane_files(tmp_path, "1e300 590 610 580 620 570")
    # warnings are errors in this suite: numpy's "overflow encountered in cast" would fail the run
    rc, out, err = run_cli(["evaluate", "culane", "--gt", gt, "--pred", pred, "--list", lst], capsys)
    assert rc == 0 and "RuntimeWarning" not in err and "total" in out


# ------------------------------------------------------------------------------------------------ the top-level handler
@pytest.mark.parametrize("exc, expected", [
    (MemoryError(), "lanebench info: error: out of memory; see 'Resource bounds' in the README"),
    (OSError(errno.EACCES, "Permission denied", "/data/x.json"), "lanebench info: error: /data/x.json: permission "
                                                                "denied"),
])
def test_cli_maps_os_and_memory_errors_to_one_line(monkeypatch, capsys, exc, expected):
    import lanebench.commands.info as info

    def boom(args):
        raise exc

    monkeypatch.setattr(info, "run", boom)
    monkeypatch.delenv("LANEBENCH_DEBUG", raising=False)
    rc, _, err = run_cli(["info", "x.jsonl"], capsys)
    assert rc == 1 and one_error_line(err).startswith(expected)
    monkeypatch.setenv("LANEBENCH_DEBUG", "1")
    with pytest.raises(type(exc)):
        main(["info", "x.jsonl"])


# ------------------------------------------------------------------------------------------------ 14: memory
def test_14_chunked_reading_gives_the_numbers_of_the_whole_file(shared_fixtures):
    from lanebench.evaluators import tusimple as ev
    from lanebench.evaluators import tusimple_files as tf

    cases = shared_fixtures / "official/cases/tusimple"
    gt = str(cases / "gt.json")
    for pred in sorted((cases / "pred").glob("*.json")):
        whole = tf.read_submission(str(pred), gt)
        for size in (1, 5, 36):
            got = []
            for sub in tf.iter_submission(str(pred), gt, chunk=size):
                got.extend(ev._result(sub.images, sub.batch, sub.num_gt, ev.OFFICIAL).frames)
            assert got == list(ev._result(whole.images, whole.batch, whole.num_gt, ev.OFFICIAL).frames), (pred, size)


def test_14_chunked_reading_keeps_lane_py_error_order(tmp_path):
    from lanebench.evaluators import tusimple_files as tf
    from lanebench.evaluators.tusimple_rules import MSG_COUNT, MSG_KEYS, MSG_LOAD, OfficialCheckError

    gt, pred = tusimple_files(tmp_path, 6)
    lines = pred.read_text(encoding="utf-8").splitlines()
    bad_record = json.dumps({"raw_file": "clips/0/1/20.jpg", "lanes": []})  # no run_time: lane.py's MSG_KEYS

    def first_error(pred_lines, chunk):
        pred.write_text("\n".join(pred_lines) + "\n", encoding="utf-8")
        with pytest.raises(OfficialCheckError) as info:
            list(tf.iter_submission(str(pred), str(gt), chunk=chunk))
        return info.value

    for chunk in (None, 1, 2, 4):
        err = first_error([lines[0], bad_record, *lines[2:]], chunk)
        assert (err.message, err.line) == (MSG_KEYS, 2)
        err = first_error([lines[0], bad_record, *lines[2:5], "not json"], chunk)  # a load error anywhere wins
        assert (err.message, err.line) == (MSG_LOAD, 6)
        err = first_error([lines[0], bad_record, *lines[2:5]], chunk)  # then the line counts
        assert err.message == MSG_COUNT


# ------------------------------------------------------------------ the newer readers (CurveLanes, OpenLane, own data)
@pytest.fixture(scope="module")
def synth_roots(tmp_path_factory):
    """Two-frame synthetic CurveLanes and OpenLane 2D datasets (``lanebench synth``), built once."""
    from lanebench.synth import generate

    root = tmp_path_factory.mktemp("newer_readers")
    generate("curvelanes", root / "curvelanes", frames=None, seed=0, splits={"valid": 2})
    generate("openlane2d", root / "openlane2d", frames=None, seed=0, splits={"validation": 2})
    return root


def _copy(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


def test_11_curvelanes_list_with_non_utf8_bytes_names_file_and_line(synth_roots, tmp_path, capsys):
    """Before: ``'utf-8' codec can't decode byte 0xff in position 5`` from convert and evaluate, no file name."""
    root = _copy(synth_roots / "curvelanes", tmp_path / "cl")
    lst = root / "valid/valid.txt"
    lines = lst.read_bytes().splitlines(keepends=True)
    lst.write_bytes(lines[0] + b"valid/images/\xff" + lines[1])
    rc, _, err = run_cli(["convert", "curvelanes", "--root", root, "--split", "valid", "--out", tmp_path / "i.jsonl",
                          "--no-progress"], capsys)
    assert rc == 1 and f"{lst}:2: not UTF-8 text (byte 0xff at column 14" in one_error_line(err)
    rc, _, err = run_cli(["evaluate", "curvelanes", "--gt", root, "--pred", tmp_path, "--split", "valid"], capsys)
    assert rc == 1 and f"{lst}:2: not UTF-8 text (byte 0xff" in one_error_line(err)


def test_11_newer_json_readers_report_deep_nesting_and_bad_bytes_at_the_file(synth_roots, tmp_path):
    """Before: a file of 200,000 ``[`` escaped as ``RecursionError`` from every one of these readers."""
    from lanebench.converters import curvelanes_sizes, labelme, openlane2d
    from lanebench.evaluators import curvelanes_io

    deep = tmp_path / "deep.json"
    deep.write_text("[" * 200_000, encoding="utf-8")
    readers = {
        "curvelanes_io.load_json": lambda p: curvelanes_io.load_json(str(p)),
        "curvelanes_sizes.read_image_sizes": curvelanes_sizes.read_image_sizes,
        "openlane2d.read_label": lambda p: openlane2d.read_label(p, image_path="a.jpg"),
        "labelme.read_file": lambda p: labelme.read_file(p, root=tmp_path),
    }
    for name, read in readers.items():
        with pytest.raises(LaneFormatError, match="JSON nested too deeply") as info:
            read(deep)
        assert info.value.path == str(deep), name
    bad = tmp_path / "bad.json"
    bad.write_bytes(b'{\n"a": "\xe9"}')
    for name, read in readers.items():
        with pytest.raises(LaneFormatError, match=r"bad\.json:2: not UTF-8 text \(byte 0xe9 at column 7") as info:
            read(bad)
        assert info.value.path == str(bad), name
    # the CurveLanes converter reads its label files itself
    root = _copy(synth_roots / "curvelanes", tmp_path / "cl")
    label = sorted((root / "valid/labels").glob("*.lines.json"))[0]
    label.write_text("[" * 200_000, encoding="utf-8")
    from lanebench.converters import curvelanes

    with pytest.raises(LaneFormatError, match="JSON nested too deeply") as info:
        list(curvelanes.read_dataset(root, split="valid"))
    assert info.value.path == str(label)


def test_11_list_files_of_openlane_labelme_masks_name_non_utf8_lines(tmp_path):
    """Before: a bare ``UnicodeDecodeError`` from each list reader."""
    from lanebench.converters import labelme, masks, openlane2d

    lst = tmp_path / "list.txt"
    lst.write_bytes(b"a.json\nb\x80.json\n")
    for read in (lambda: openlane2d.read_list(lst), lambda: list(labelme.read_dataset(tmp_path, list_path=lst)),
                 lambda: list(masks.read_dataset(tmp_path, list_path=lst))):
        with pytest.raises(LaneFormatError, match=r"list\.txt:2: not UTF-8 text \(byte 0x80 at column 2"):
            read()


def test_11_openlane_number_too_large_for_a_float_is_an_error_at_its_line(synth_roots, tmp_path, capsys):
    """Before: ``1e309`` in a label's ``intrinsic`` became ``inf``, kept in the frame's attributes, and the index
    writer stopped with ``Out of range float values are not JSON compliant`` (no file named)."""
    root = _copy(synth_roots / "openlane2d", tmp_path / "ol")
    label = sorted((root / "validation").rglob("*.json"))[0]
    doc = json.loads(label.read_text(encoding="utf-8"))
    text = json.dumps(doc, indent=1).replace(str(doc["intrinsic"][0][0]), "1e309", 1)
    label.write_text(text, encoding="utf-8")
    line = text[:text.index("1e309")].count("\n") + 1
    rc, _, err = run_cli(["convert", "openlane2d", "--root", root, "--split", "validation", "--out",
                          tmp_path / "i.jsonl", "--no-progress"], capsys)
    assert rc == 1
    assert one_error_line(err).endswith(f"{label}:{line}: number 1e309 is not finite (NaN or too large for a float)")
    assert not (tmp_path / "i.jsonl").exists()


def test_11_cvat_unknown_encoding_and_entity_expansion_are_one_error_line(tmp_path, capsys):
    """Before: an ``encoding`` no codec has escaped as ``LookupError``.  Entities: expat expands internal ones
    (billion laughs), so the DOCTYPE that declares them is refused before any expansion."""
    xml = tmp_path / "annotations.xml"
    xml.write_text('<?xml version="1.0" encoding="utf9999"?>\n<annotations></annotations>\n', encoding="utf-8")
    rc, _, err = run_cli(["convert", "cvat", "--root", tmp_path, "--out", tmp_path / "i.jsonl", "--no-progress"],
                         capsys)
    assert rc == 1 and f"{xml}:1: invalid XML: unknown encoding: utf9999" in one_error_line(err)
    ents = "".join(f'<!ENTITY l{k} "{f"&l{k - 1};" * 10}">' for k in range(1, 10))
    xml.write_text(f'<?xml version="1.0"?>\n<!DOCTYPE annotations [<!ENTITY l0 "lol">{ents}]>\n'
                   '<annotations><image id="0" name="&l9;" width="4" height="4"/></annotations>\n', encoding="utf-8")
    rc, _, err = run_cli(["convert", "cvat", "--root", tmp_path, "--out", tmp_path / "i.jsonl", "--no-progress"],
                         capsys)
    assert rc == 1 and f"{xml}:2:" in one_error_line(err) and "DOCTYPE" in one_error_line(err)


@pytest.mark.parametrize("damage", ["truncate", "flip"])
def test_11_mask_that_is_not_a_decodable_png_is_one_line_naming_the_file(tmp_path, capfd, damage):
    """Before: the error named the file, but libpng first printed its own ``libpng error: IDAT: CRC error`` /
    OpenCV ``[ WARN ...] PNG input buffer is incomplete`` lines to the process's stderr (captured here at the fd)."""
    import cv2

    good = np.zeros((64, 64), np.uint8)
    good[:, 4:9] = 1
    ok, buf = cv2.imencode(".png", good)
    data = buf.tobytes()
    idat = data.index(b"IDAT")
    data = data[:idat + 12] if damage == "truncate" else data[:idat + 6] + bytes([data[idat + 6] ^ 4]) + data[idat + 7:]
    (tmp_path / "m").mkdir()
    bad = tmp_path / "m/0.png"
    bad.write_bytes(data)
    rc, _, err = run_cli(["convert", "masks", "--root", tmp_path, "--mask-dir", "m", "--out", tmp_path / "i.jsonl",
                          "--no-progress"], capfd)
    assert rc == 1 and f"{bad}: not a readable PNG image: " in one_error_line(err)
    assert len([ln for ln in err.splitlines() if ln.strip()]) == 1, err


def test_11_openlane_list_entry_with_a_nul_byte_is_opened_as_the_cpp_opens_it(synth_roots, tmp_path, capsys):
    """Before: ``embedded null byte`` (a ValueError from ``open``, no file named).  The C++ opens the path's
    ``c_str()``, which ends at the NUL: here a file that does not exist, so the frame scores as unreadable."""
    root = synth_roots / "openlane2d"
    labels = sorted(p.relative_to(root / "validation").as_posix() for p in (root / "validation").rglob("*.json"))
    lst = tmp_path / "list.txt"
    lst.write_bytes(b"".join(e[:-5].encode() + (b"\0x" if k == 0 else b"") + b".jpg\n" for k, e in enumerate(labels)))
    gt = os.path.join(str(root / "validation"), "")
    rc, out, err = run_cli(["evaluate", "openlane2d", "--gt", gt, "--pred", gt, "--list", lst], capsys)
    assert rc == 0 and "Traceback" not in err
    assert f"1 of {len(labels)} annotation files could not be opened" in err


@pytest.mark.parametrize(("suffix", "text", "message"), [(".json", "[" * 200_000, "JSON nested too deeply"),
                                                         (".toml", "a = " + "[" * 200_000, "TOML nested too deeply")])
def test_4_deeply_nested_cache_geometry_file_is_one_error_line(tmp_path, suffix, text, message):
    """Before: ``cache build --geometry`` of 200,000 ``[`` escaped as ``RecursionError`` (found by the long fuzz)."""
    from lanebench.commands.cache import load_geometry_file

    path = tmp_path / f"g{suffix}"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(LaneFormatError, match=message) as info:
        load_geometry_file(path)
    assert info.value.path == str(path)


@pytest.mark.parametrize("lane, message", [
    ("5", "lane 0 is a int, not a list of points: UFLDv2's read_label fails on it"),
    ("null", "lane 0 is a NoneType, not a list of points: UFLDv2's read_label fails on it"),
    ('[{"x": 1' + "0" * 400 + ', "y": 1}]', "lane 0 point 0: UFLDv2's read_label raises OverflowError"),
])
def test_11_curvelanes_ufldv2_lane_not_a_list_or_huge_integer_names_the_file(synth_roots, tmp_path, capsys, lane,
                                                                             message):
    """Before: ``--impl ufldv2`` stopped with a bare ``TypeError: object of type 'int' has no len()`` (a lane that
    is a number or null) or ``OverflowError`` (a 400-digit integer); condlanenet already named the file."""
    from lanebench.converters import curvelanes

    root = _copy(synth_roots / "curvelanes", tmp_path / "cl")
    pred = curvelanes.write_prediction_files(list(curvelanes.read_dataset(root, split="valid")), tmp_path / "pred")
    label = sorted((root / "valid/labels").glob("*.lines.json"))[0]
    label.write_text('{"Lines": [' + lane + "]}", encoding="utf-8")
    rc, _, err = run_cli(["evaluate", "curvelanes", "--gt", root, "--pred", pred, "--split", "valid",
                          "--impl", "ufldv2"], capsys)
    line = one_error_line(err)
    assert rc == 1 and str(label) in line and message in line, line


def _openlane_pred_with(root: Path, tmp_path: Path, value: str) -> tuple[str, Path]:
    """A copy of the validation labels as predictions, the first uv value of the first file replaced by ``value``
    (the text of a JSON value)."""
    pred = _copy(root / "validation", tmp_path / "pred")
    label = sorted(pred.rglob("*.json"))[0]
    text = label.read_text(encoding="utf-8")
    start = text.index('"uv":[[') + len('"uv":[[')
    end = min(text.index(",", start), text.index("]", start))
    label.write_text(text[:start] + value + text[end:], encoding="utf-8")
    return os.path.join(str(pred), ""), label


def test_11_openlane_eval_huge_integer_in_uv_is_read_as_the_slow_path_reads_it(synth_roots, tmp_path, capsys):
    """Before: a 400-digit integer in ``uv`` escaped from the fast path as ``OverflowError`` (numpy's float
    conversion); now the slow path, which reads numbers as cJSON does, decides."""
    from lanebench.evaluators import openlane2d_io as io

    pred, label = _openlane_pred_with(synth_roots / "openlane2d", tmp_path, "1" + "0" * 400)
    text = label.read_text(encoding="utf-8")
    fast, slow = io.parse_lane_text(text, path=str(label)), io._parse_slow(text, str(label))
    assert (fast.categories, fast.skipped, fast.status) == (slow.categories, slow.skipped, slow.status)
    assert all(np.array_equal(a, b) for a, b in zip(fast.lanes, slow.lanes, strict=True))
    gt = os.path.join(str(synth_roots / "openlane2d" / "validation"), "")
    rc, out, err = run_cli(["evaluate", "openlane2d", "--gt", gt, "--pred", pred], capsys)
    assert rc == 0 and "Traceback" not in err, err


@pytest.mark.parametrize("value", ['"100"', "true"])
def test_11_openlane_eval_string_or_bool_uv_value_is_refused_by_both_paths(synth_roots, tmp_path, capsys, value):
    """Before: ``"100"`` was read as 100 by the fast path (numpy converts strings) but refused by the slow path, so
    the answer depended on which path a file took."""
    from lanebench.evaluators import openlane2d_io as io

    pred, label = _openlane_pred_with(synth_roots / "openlane2d", tmp_path, value)
    text = label.read_text(encoding="utf-8")
    for parse in (lambda: io.parse_lane_text(text, path=str(label)), lambda: io._parse_slow(text, str(label))):
        with pytest.raises(LaneFormatError, match=r"lane 0: uv value .* is not a number"):
            parse()
    gt = os.path.join(str(synth_roots / "openlane2d" / "validation"), "")
    rc, _, err = run_cli(["evaluate", "openlane2d", "--gt", gt, "--pred", pred], capsys)
    line = one_error_line(err)
    assert rc == 1 and str(label) in line and "is not a number" in line, line


@pytest.mark.parametrize("where", ["uv", "category"])
def test_11_openlane_convert_huge_integer_is_one_error_line_naming_the_file(synth_roots, tmp_path, capsys, where):
    """Before: a 400-digit integer in a label's ``uv`` or ``category`` escaped as ``OverflowError`` (numpy's and
    ``float()``'s conversion), no file named."""
    root = _copy(synth_roots / "openlane2d", tmp_path / "ol")
    label = sorted((root / "validation").rglob("*.json"))[0]
    doc = json.loads(label.read_text(encoding="utf-8"))
    if where == "uv":
        doc["lane_lines"][0]["uv"][0][0] = 10 ** 400
    else:
        doc["lane_lines"][0]["category"] = 10 ** 400
    label.write_text(json.dumps(doc), encoding="utf-8")
    rc, _, err = run_cli(["convert", "openlane2d", "--root", root, "--split", "validation", "--out",
                          tmp_path / "i.jsonl", "--no-progress"], capsys)
    line = one_error_line(err)
    assert rc == 1 and str(label) in line and f"lane 0: '{where}'" in line, line
    assert not (tmp_path / "i.jsonl").exists()


def test_11_curvelanes_convert_huge_integer_is_not_a_finite_number_naming_the_file(synth_roots, tmp_path, capsys):
    """Before: a 400-digit JSON integer as a coordinate escaped ``_value`` as ``OverflowError`` from
    ``float()``; now it is the "not a finite number" error that ``1e400`` already gave."""
    root = _copy(synth_roots / "curvelanes", tmp_path / "cl")
    label = sorted((root / "valid/labels").glob("*.lines.json"))[0]
    label.write_text('{"Lines": [[{"x": 1' + "0" * 400 + ', "y": 1}, {"x": 2, "y": 2}]]}', encoding="utf-8")
    rc, _, err = run_cli(["convert", "curvelanes", "--root", root, "--split", "valid", "--out", tmp_path / "i.jsonl",
                          "--no-progress"], capsys)
    line = one_error_line(err)
    assert rc == 1 and str(label) in line and "not a finite number" in line, line
    assert not (tmp_path / "i.jsonl").exists()


@pytest.mark.parametrize("size", ["Infinity", "1e400", "NaN", "-Infinity"])
def test_11_labelme_non_finite_image_size_is_refused_naming_the_file(tmp_path, size):
    """Before: ``imageHeight: Infinity`` (or ``1e400``) escaped as ``OverflowError`` from ``int()``, ``NaN`` as a
    ``ValueError`` without the file's name."""
    from lanebench.converters import labelme

    path = tmp_path / "a.json"
    path.write_text('{"version": "5.0.1", "shapes": [{"label": "lane", "points": [[1, 2], [3, 4]], '
                    '"shape_type": "linestrip"}], "imagePath": "a.jpg", "imageHeight": ' + size
                    + ', "imageWidth": 640}', encoding="utf-8")
    with pytest.raises(LaneFormatError, match="imageHeight must be a positive integer") as info:
        labelme.read_file(path, root=tmp_path)
    assert info.value.path == str(path)


def test_openlane_eval_without_list_adds_the_slash_to_pred_as_to_gt(synth_roots, tmp_path, capsys):
    """Before: without ``--list`` the walk added the trailing ``/`` to ``--gt`` only, so ``--pred preds`` read
    ``predsvalidation/...`` (or ``preds<segment>/...``) and every prediction counted as missing."""
    gt = synth_roots / "openlane2d" / "validation"
    pred = _copy(gt, tmp_path / "preds")
    for p in (str(pred), os.path.join(str(pred), "")):
        rc, out, err = run_cli(["evaluate", "openlane2d", "--gt", gt, "--pred", p, "--json", tmp_path / "r.json"],
                               capsys)
        assert rc == 0 and "could not be opened" not in err, err
        counts = json.loads((tmp_path / "r.json").read_text(encoding="utf-8"))["metrics"]["groups"]["total"]["0.3"]
        assert counts["tp"] > 0 and (counts["fp"], counts["fn"], counts["f1"]) == (0, 0, 1.0), counts


@pytest.mark.parametrize("image", ["validation/seg/../../../evil.jpg", "../evil.jpg"])
def test_8_openlane_writers_refuse_an_image_path_that_leaves_the_folder(tmp_path, image):
    """Before: ``write_dataset`` and ``write_predictions`` wrote ``OUT/<image path>.json`` as it came, so a
    frame whose image path held ``..`` wrote outside the output folder."""
    from lanebench.converters import openlane2d

    out = tmp_path / "a" / "out"
    for write in (openlane2d.write_dataset, openlane2d.write_predictions):
        with pytest.raises(LaneFormatError, match="leaves the output folder"):
            write([Frame(image, (1280, 1920), [])], out)
    assert [p for p in tmp_path.rglob("*.json")] == []


def test_9_openlane_and_curvelanes_writers_do_not_follow_a_planted_folder_link(tmp_path):
    """Before: both writers created folders with ``mkdir(parents=True)``, which goes through a link planted below
    the output folder; now through :func:`lanebench.outputs.make_dirs`, as the CULane and LLAMAS writers."""
    from lanebench.converters import curvelanes, openlane2d
    from lanebench.outputs import OutputError

    outside = tmp_path / "outside"
    outside.mkdir()
    lane = [np.array([[10.0, 700.0], [20.0, 600.0]])]
    cases = [(openlane2d.write_dataset, "validation", Frame("validation/seg/1.jpg", (1280, 1920), lane)),
             (openlane2d.write_predictions, "validation", Frame("validation/seg/1.jpg", (1280, 1920), lane)),
             (curvelanes.write_dataset, "valid", Frame("valid/images/a.jpg", (1440, 2560), lane))]
    for k, (write, folder, frame) in enumerate(cases):
        out = tmp_path / f"out{k}"
        out.mkdir()
        (out / folder).symlink_to(outside, target_is_directory=True)
        with pytest.raises(OutputError, match="symbolic link"):
            write([frame], out)
    out = tmp_path / "pred_link"
    out.symlink_to(outside, target_is_directory=True)  # the folder the user names may be a link
    curvelanes.write_predictions([Frame("valid/images/a.jpg", (1440, 2560), lane)], out)
    assert [p.name for p in outside.iterdir()] == ["a.lines.json"]


def test_11_curvelanes_png_image_of_zero_size_is_one_error_line_naming_it(synth_roots, tmp_path, capsys):
    """Before: a PNG header with a zero height was taken as the image's size (the JPEG reader refuses it), and
    UFLDv2's scaling divided by it later (``ZeroDivisionError``)."""
    import struct
    import zlib

    from lanebench.converters import curvelanes

    root = _copy(synth_roots / "curvelanes", tmp_path / "cl")
    pred = curvelanes.write_prediction_files(list(curvelanes.read_dataset(root, split="valid")), tmp_path / "pred")
    image = sorted((root / "valid/images").glob("*.jpg"))[0]
    ihdr = b"IHDR" + struct.pack(">IIBBBBB", 2560, 0, 8, 2, 0, 0, 0)
    image.write_bytes(b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + ihdr + struct.pack(">I", zlib.crc32(ihdr)))
    for argv in (["convert", "curvelanes", "--root", root, "--split", "valid", "--out", tmp_path / "i.jsonl",
                  "--no-progress"],
                 ["evaluate", "curvelanes", "--gt", root, "--pred", pred, "--split", "valid", "--impl", "ufldv2"]):
        rc, _, err = run_cli(argv, capsys)
        line = one_error_line(err)
        assert rc == 1 and f"{image}: PNG image size 2560x0" in line, (argv[0], line)


def test_6_llamas_image_list_with_non_utf8_bytes_names_file_and_line(tmp_path):
    """Before: ``read_image_list`` (the images ``predict`` runs on) used ``Path.read_text`` and stopped with a bare
    ``UnicodeDecodeError``."""
    from lanebench.converters import llamas

    lst = tmp_path / "images.txt"
    lst.write_bytes(b"color_images/valid/a/1_color_rect.png\ncolor_images/valid/\xff/2_color_rect.png\n")
    with pytest.raises(LaneFormatError, match=r"images\.txt:2: not UTF-8 text \(byte 0xff") as info:
        llamas.read_image_list(lst)
    assert info.value.path == str(lst)
    lst.write_bytes(b"/color_images/valid/a/1_color_rect.png\n\n")
    assert [f.image_path for f in llamas.read_image_list(lst)] == ["color_images/valid/a/1_color_rect.png"]
