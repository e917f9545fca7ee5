"""``lanebench convert`` and ``lanebench info`` from the command line."""

from __future__ import annotations

import json

import pytest

from lanebench.benchmarks import benchmark_names, get_benchmark
from lanebench.cli import main
from lanebench.converters import get_converter


@pytest.mark.parametrize("dataset", benchmark_names("converter"))
def test_help_lists_the_splits_the_converter_accepts(dataset, capsys):
    """The registry's splits are splits the converter accepts, and ``convert --help`` lists them."""
    conv = get_converter(dataset)
    spec = get_benchmark(dataset)
    assert set(spec.splits) <= set(conv.SPLITS)  # TuSimple also takes its label files' stems
    with pytest.raises(SystemExit):
        main(["convert", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert dataset in text
    if spec.splits:
        assert f"{dataset}: {', '.join(spec.splits)}" in text


def test_convert_needs_a_split_or_a_list(capsys, tmp_path):
    with pytest.raises(SystemExit) as info:
        main(["convert", "culane", "--root", str(tmp_path), "--out", str(tmp_path / "x.jsonl")])
    assert info.value.code == 2
    assert "one of the arguments --list --split is required" in capsys.readouterr().err


def test_convert_stores_an_absolute_root_and_info_reads_it(tmp_path, monkeypatch, capsys):
    from lanebench.synth import generate

    generate("culane", tmp_path / "data", frames=12, seed=3, progress=False)
    monkeypatch.chdir(tmp_path)
    assert main(["convert", "culane", "--root", "data", "--split", "test", "--out", "t.jsonl", "--no-progress"]) == 0
    header = json.loads((tmp_path / "t.jsonl").read_text().splitlines()[0])
    assert header["source_root"] == str((tmp_path / "data").resolve())
    capsys.readouterr()
    assert main(["info", "t.jsonl"]) == 0
    out = capsys.readouterr().out
    assert "dataset:           culane" in out and "image sizes:       590x1640 (HxW)" in out


def test_skip_reports_missing_labels_in_one_line(tmp_path, capsys):
    root = tmp_path / "culane"
    (root / "list").mkdir(parents=True)
    (root / "list" / "test.txt").write_text("".join(f"/d/v.MP4/{i:05d}.jpg\n" for i in range(50)))
    rc = main(["convert", "culane", "--root", str(root), "--split", "test", "--out", str(tmp_path / "t.jsonl"),
               "--on-error", "skip", "--no-progress"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "wrote 0 frames" in out
    assert "skipped 50 frame(s): 50 x label file not found" in out
    assert "... and 30 more" in out
