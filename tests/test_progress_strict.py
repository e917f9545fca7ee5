"""Progress bars (stderr, a terminal only, --no-progress) for evaluate and show; --strict and the missing-files
warning of evaluate."""

from __future__ import annotations

import io
import shutil
import sys
from pathlib import Path

import pytest

from lanebench.cli import main
from lanebench.parallel import map_chunks, run_chunked
from lanebench.progress import current, progress_bar, wanted


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.fixture(scope="module")
def culane(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("prog") / "culane"
    assert main(["synth", "culane", str(root), "--frames", "42", "--seed", "2"]) == 0
    return root


def _evaluate(culane: Path, pred: Path, *extra: str) -> list[str]:
    return ["evaluate", "culane", "--gt", f"{culane}/", "--pred", f"{pred}/", "--list",
            str(culane / "list" / "test.txt"), *extra]


def test_bar_counts_every_item_of_the_chunked_runner():
    stream = _Terminal()
    with progress_bar("x", enabled=True, stream=stream) as bar:
        assert current() is bar
        assert run_chunked(lambda xs: [x + 1 for x in xs], list(range(250)), 1) == list(range(1, 251))
        assert (bar.total, bar.done) == (250, 250)
        assert sum(map_chunks(len, list(range(40)), 2)) == 40  # on joblib workers, ticked as chunks come back
        assert (bar.total, bar.done) == (290, 290)
        with progress_bar("inner", enabled=False):  # a disabled bar hides the outer one from the work inside
            assert current() is None
            run_chunked(lambda xs: xs, [1, 2], 1)
        assert bar.total == 290
    assert current() is None and "x" in stream.getvalue()
    assert not wanted(False, io.StringIO()) and wanted(False, _Terminal()) and not wanted(True, _Terminal())


def test_evaluate_shows_a_bar_on_a_terminal_only(culane, monkeypatch, capsys):
    assert main(_evaluate(culane, culane)) == 0
    assert "evaluate culane" not in capsys.readouterr().err  # not a terminal: no bar
    fake = _Terminal()
    monkeypatch.setattr(sys, "stderr", fake)
    assert main(_evaluate(culane, culane)) == 0
    assert "evaluate culane" in fake.getvalue() and "image" in fake.getvalue()
    fake.seek(0)
    fake.truncate()
    assert main(_evaluate(culane, culane, "--no-progress")) == 0
    assert "evaluate culane" not in fake.getvalue()


def test_show_lanes_shows_a_bar_on_a_terminal(culane, tmp_path, monkeypatch):
    fake = _Terminal()
    monkeypatch.setattr(sys, "stderr", fake)
    argv = ["show", "lanes", "--dataset", "culane", "--gt", str(culane), "--pred", str(culane), "--out",
            str(tmp_path / "pics"), "--worst", "2"]
    assert main(argv) == 0
    assert "show lanes: scoring" in fake.getvalue() and "show lanes: drawing" in fake.getvalue()
    fake.seek(0)
    fake.truncate()
    assert main([*argv, "--no-progress"]) == 0
    assert "show lanes" not in fake.getvalue()


def test_missing_predictions_warning_and_strict(culane, tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(_evaluate(culane, empty)) == 0
    err = capsys.readouterr().err
    assert "prediction files were not found" in err and "the folder holds 0 .lines.txt files in all" in err
    assert f"the list is {culane / 'list' / 'test.txt'}" in err
    assert main(_evaluate(culane, empty, "--strict")) == 1
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith(f"lanebench evaluate culane: error: {empty}/: ") and "--strict" in last


def test_predictions_written_for_another_list(culane, tmp_path, capsys):
    """Predictions of the val frames scored against the test list: the warning says what the folder holds."""
    other = tmp_path / "val_pred"
    val = [line.strip().lstrip("/") for line in (culane / "list" / "val.txt").read_text().splitlines() if line]
    for image in val:
        src = culane / (image.rsplit(".", 1)[0] + ".lines.txt")
        dst = other / src.relative_to(culane)
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(src, dst)
    assert main(_evaluate(culane, other)) == 0
    err = capsys.readouterr().err
    assert f"the folder holds {len(val)} .lines.txt files in all" in err
    # a few missing files: no folder count (most are there), and --strict still refuses them
    some = tmp_path / "some"
    shutil.copytree(culane, some, ignore=shutil.ignore_patterns("*.jpg", "*.png", "list"))
    test_entries = [line.strip().lstrip("/") for line in (culane / "list" / "test.txt").read_text().splitlines()]
    victim = some / (test_entries[0].rsplit(".", 1)[0] + ".lines.txt")
    victim.unlink()
    assert main(_evaluate(culane, some)) == 0
    err = capsys.readouterr().err
    assert f"1 of {len(test_entries)} prediction files were not found" in err and "the folder holds" not in err
    assert main(_evaluate(culane, some, "--strict")) == 1
    assert "1 prediction file was not found" in capsys.readouterr().err
