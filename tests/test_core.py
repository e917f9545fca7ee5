"""Frame validation, the annotation index and the error type."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest

from lanebench.errors import LaneFormatError, SkipLog, handle
from lanebench.frame import Frame
from lanebench.index import IndexHeader, iter_index, read_header, read_index, write_index
from lanebench.stats import summarize


def _frame() -> Frame:
    return Frame("a/b.jpg", (590, 1640), [[(0.1, 590), (-14.426, 580)], []],
                 lane_attrs=[{"slot": 1}, {"slot": 2}], attrs={"split": "test", "category": "normal"})


def test_frame_is_frozen_and_read_only():
    f = _frame()
    with pytest.raises(AttributeError):
        f.image_path = "x"  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        f.lanes[0][0, 0] = 3.0
    with pytest.raises(TypeError):
        f.attrs["split"] = "train"  # type: ignore[index]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"lanes": [[(1, 2, 3)]]}, r"lane 0: expected an array of shape \(N, 2\)"),
        ({"lanes": [[(np.nan, 2)]]}, "finite"),
        ({"lanes": [[(np.inf, 2)]]}, "finite"),
        ({"image_size": (590,)}, "image_size"),
        ({"image_size": (590.0, 1640)}, "image_size"),
        ({"image_path": "/abs.jpg"}, "relative"),
        ({"lanes": [[(1, 2)]], "lane_attrs": [{}, {}]}, "lane_attrs has 2 entries but there are 1 lanes"),
    ],
)
def test_frame_rejects_bad_input(kwargs, match):
    args = {"image_path": "a.jpg", "image_size": (2, 2), "lanes": [], "lane_attrs": None, "attrs": {}}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        Frame(**args)


def test_index_round_trip_is_exact(tmp_path):
    frames = [_frame(), Frame.empty("c.jpg", (720, 1280)),
              Frame("d.jpg", (720, 1280), [[(0.1 + 0.2, 1 / 3)]], attrs={"h_samples": [240, 250]})]
    path = tmp_path / "idx.jsonl"
    header = IndexHeader("culane", "test", "1", "/data")
    assert write_index(path, header, frames) == 3
    got_header, got = read_index(path)
    assert got_header == header
    assert got == frames
    assert got[2].lanes[0][0, 0] == 0.1 + 0.2  # shortest repr round-trips the bits


def test_index_errors_name_file_and_line(tmp_path):
    path = tmp_path / "bad.jsonl"
    write_index(path, IndexHeader("tusimple", None, "1", None), [_frame()])
    with open(path, "a") as fh:
        fh.write('{"image": "x.jpg", "size": [1, 1], "lanes": [{"points": [[1, 2, 3]]}]}\n')
        fh.write('{"image": \n')
    with pytest.raises(LaneFormatError, match=r"bad\.jsonl:3: bad frame record") as info:
        list(iter_index(path))
    assert info.value.line == 3
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:2] + lines[3:]) + "\n")
    with pytest.raises(LaneFormatError, match=r"bad\.jsonl:3: invalid JSON"):
        list(iter_index(path))


def test_index_rejects_other_files_and_versions(tmp_path):
    path = tmp_path / "x.jsonl"
    path.write_text('{"image": "a.jpg"}\n')
    with pytest.raises(LaneFormatError, match="not a lanebench index"):
        read_header(path)
    path.write_text(json.dumps({"lanebench_index": 99, "dataset": "culane", "converter_version": "1"}) + "\n")
    with pytest.raises(LaneFormatError, match="schema version 99"):
        read_header(path)


def test_error_pickles_with_fields():
    err = pickle.loads(pickle.dumps(LaneFormatError("f.txt", 7, "odd coordinate count")))
    assert (err.path, err.line, err.reason, str(err)) == ("f.txt", 7, "odd coordinate count",
                                                          "f.txt:7: odd coordinate count")


def test_skip_summary_groups_by_kind_and_stays_short():
    log = SkipLog()
    for i in range(1000):
        log.add(LaneFormatError(f"{i}.lines.txt", None, f"label file not found (listed at l.txt:{i})",
                                kind="label file not found"))
    for i in range(12):
        log.add(LaneFormatError("a.json", i, f"odd problem {i}"))
    text = log.summary()
    assert text.startswith("skipped 1012 frame(s): 1000 x label file not found, 1 x odd problem 0")
    assert text.endswith("5 x 5 other kinds of problem")
    err = pickle.loads(pickle.dumps(log.errors[0]))
    assert (err.kind, err.line) == ("label file not found", None)


def test_skip_log_and_handle():
    log = SkipLog()
    handle(LaneFormatError("a", 1, "r1"), "skip", log)
    handle(LaneFormatError("a", 2, "r1"), "skip", log)
    assert log.summary() == "skipped 2 frame(s): 2 x r1"
    with pytest.raises(LaneFormatError):
        handle(LaneFormatError("a", 3, "r2"), "raise", log)


def test_summary_counts():
    s = summarize([_frame(), Frame.empty("c.jpg", (720, 1280), split="test")])
    assert s.frames == 2
    assert dict(s.lanes_per_frame) == {2: 1, 0: 1}
    assert s.empty_lanes == 1
    assert dict(s.splits) == {"test": 2}
    assert "frames:            2" in s.format()


def test_failed_index_write_leaves_no_files(tmp_path):
    def frames():
        yield _frame()
        raise LaneFormatError("src.json", 5, "truncated JSON")

    out = tmp_path / "out.jsonl"
    with pytest.raises(LaneFormatError):
        write_index(out, IndexHeader("tusimple", None, "1", None), frames())
    assert list(tmp_path.iterdir()) == []


def test_cli_reports_bad_options_without_traceback(capsys, tmp_path):
    from lanebench.cli import main

    rc = main(["convert", "culane", "--root", str(tmp_path), "--split", "nope", "--out", str(tmp_path / "x.jsonl")])
    assert rc == 1
    err = capsys.readouterr().err
    assert err.startswith("lanebench convert: error:") and "Traceback" not in err


def test_summary_of_frames_without_lanes_or_labels():
    s = summarize([Frame.empty("a.png", (717, 1276), labelled=False), Frame.empty("b.png", (717, 1276))])
    text = s.format()
    assert "frames:            2 (1 without labels)" in text
    assert "points per lane:   -" in text


def test_frame_pickles():
    f = _frame()
    g = pickle.loads(pickle.dumps(f))
    assert g == f and g is not f
    assert not g.lanes[0].flags.writeable


def test_laneaf_package_and_config_import_without_torch():
    import subprocess
    import sys

    code = ("import sys, lanebench.baselines.laneaf as m, lanebench.baselines.laneaf.config; "
            "assert 'torch' not in sys.modules, 'torch imported'; m.build_model; assert 'torch' in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_import_lanebench_loads_no_numpy_and_the_cli_shortens_openblas_spin():
    """``import lanebench`` stays numpy-free (Frame is lazy), so the CLI can set OpenBLAS's spin timeout before
    numpy starts its threads (each spins ~0.13 s of CPU at the default); a value the user exported is kept."""
    import os
    import subprocess
    import sys

    code = ("import sys, os, lanebench; assert 'numpy' not in sys.modules; import lanebench.cli; "
            "assert 'numpy' not in sys.modules; print(os.environ['OPENBLAS_THREAD_TIMEOUT']); "
            "from lanebench import Frame; assert 'numpy' in sys.modules and Frame.__name__ == 'Frame'")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_THREAD_TIMEOUT"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "4"
    out = subprocess.run([sys.executable, "-c", code], env={**env, "OPENBLAS_THREAD_TIMEOUT": "9"},
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "9"
