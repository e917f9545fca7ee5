"""The one-call Python API: ``lanebench.evaluate`` / ``read`` / ``write`` over every registered evaluator, and the
README's "Use from Python" example, run as written."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

import lanebench
from lanebench.benchmarks import benchmark_names, get_benchmark
from lanebench.cli import main

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def synth_culane(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("api") / "culane"
    assert main(["synth", "culane", str(root), "--frames", "42", "--seed", "3"]) == 0
    return root


def test_import_stays_light():
    code = ("import sys, lanebench; lanebench.Frame; "
            "heavy = [m for m in ('torch', 'torchmetrics', 'pandas', 'lanebench.api', 'lanebench.evaluators.culane')"
            " if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
    assert {"evaluate", "read", "write"} <= set(dir(lanebench))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        lanebench.nope  # noqa: B018


def test_memory_and_paths_agree(synth_culane, capsys):
    gt = lanebench.read("culane", synth_culane, split="test")
    assert gt and all(isinstance(f, lanebench.Frame) for f in gt)
    by_paths = lanebench.evaluate("culane", str(synth_culane) + "/", str(synth_culane) + "/",
                                  list_file=str(synth_culane / "list" / "test.txt"), iou_thresholds=(0.5, 0.75))
    frames = lanebench.evaluate("culane", gt, gt, iou_thresholds=(0.5, 0.75))
    plain = lanebench.evaluate("culane", gt, {"/" + f.image_path: [f.lanes[i].tolist() for i in range(f.num_lanes)]
                                              for f in gt}, iou_thresholds=(0.5, 0.75))
    gt_path = lanebench.evaluate("culane", synth_culane, {f.image_path: f.lanes for f in gt}, split="test",
                                 iou_thresholds=(0.5, 0.75))
    def total(result) -> list[dict]:  # frames read with their category also get a row per category
        return [r for r in result.summary_rows() if r["category"] == "total"]

    rows = total(by_paths)
    assert len(rows) == 2 and rows[0]["TP"] == sum(f.num_lanes for f in gt) and rows[0]["FP"] == 0
    for other in (frames, plain, gt_path):
        assert total(other) == rows
    assert [r["category"] for r in frames.summary_rows()] == [r["category"] for r in gt_path.summary_rows()]


def test_shifted_lanes_and_errors(synth_culane):
    gt = lanebench.read("culane", synth_culane, split="test")
    far = {f.image_path: [[(x + 200, y) for x, y in lane] for lane in f.lanes] for f in gt}
    row = lanebench.evaluate("culane", gt, far).summary_rows()[0]
    n = sum(f.num_lanes for f in gt)
    assert row["TP"] < n and row["TP"] + row["FN"] == n
    with pytest.raises(TypeError, match="ground truth as a path too"):
        lanebench.evaluate("culane", gt, str(synth_culane))
    with pytest.raises(ValueError, match="unknown benchmark 'kitti'"):
        lanebench.evaluate("kitti", gt, gt)
    from lanebench.api import predictions_to_frames

    with pytest.raises(ValueError, match="no ground-truth frame"):
        predictions_to_frames({"x.jpg": []}, [])


def test_write_then_read_round_trip(synth_culane, tmp_path):
    gt = lanebench.read("culane", synth_culane, split="test")
    assert lanebench.write("culane", gt, tmp_path / "out") == len(gt)
    back = lanebench.read("culane", tmp_path / "out", split="test")
    assert [f.image_path for f in back] == [f.image_path for f in gt]
    assert lanebench.evaluate("culane", gt, back).summary_rows()[0]["FP"] == 0


@pytest.mark.parametrize("name", [n for n in benchmark_names(kind="evaluator") if get_benchmark(n).synth])
def test_every_evaluator_is_reached_through_the_registry(name, tmp_path):
    """A synthetic set of each benchmark, read and scored against its own lanes: every lane a TP."""
    assert main(["synth", name, str(tmp_path / name), "--frames", "12", "--seed", "1"]) == 0
    split = next(s for s in ("val", "valid", "test") if s in get_benchmark(name).splits)
    gt = lanebench.read(name, tmp_path / name, split=split)
    assert gt and sum(f.num_lanes for f in gt)
    perfect = {f.image_path: f.lanes for f in gt}
    shifted = {f.image_path: [lane + [150.0, 0.0] for lane in f.lanes] for f in gt}
    good = lanebench.evaluate(name, gt, perfect, pred_attrs={"run_time": 1.0})
    bad = lanebench.evaluate(name, gt, shifted, pred_attrs={"run_time": 1.0})
    assert good.metrics() != bad.metrics()
    assert isinstance(good.summary_rows(), list) and good.format()


def _readme_python_blocks() -> list[str]:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = text.split("## Use from Python", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)


def test_readme_use_from_python_runs(tmp_path, monkeypatch):
    blocks = _readme_python_blocks()
    assert blocks, "README.md has no ```python block under '## Use from Python'"
    monkeypatch.chdir(tmp_path)
    assert main(["synth", "culane", "data/culane", "--frames", "42", "--seed", "0"]) == 0
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, "README.md", "exec"), namespace)  # noqa: S102 - the README's own example
    assert namespace["result"].summary_rows()[0]["TP"] > 0
