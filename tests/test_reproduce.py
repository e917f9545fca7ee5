"""lanebench reproduce: an original-format checkpoint and a synthetic CULane set through the CLI (predict ->
evaluate -> compare, kept predictions, resumed run, exit statuses, protocol fingerprints); recipes; checkpoints of
another architecture; the latency protocol."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

from lanebench.app import reproduce as lib  # noqa: E402
from lanebench.baselines.laneaf import latency  # noqa: E402
from lanebench.baselines.laneaf.registry import build_model  # noqa: E402
from lanebench.cli import main  # noqa: E402
from lanebench.errors import LaneFormatError  # noqa: E402

PAPER_TABLES = Path(__file__).parent / "data" / "paper_tables"

#: The test recipe: the paper's ENet row on CULane, four of its cells, scored on a synthetic test split.
RECIPE = """
[recipe]
title = "test: LaneAF (ENet) on a synthetic CULane test split"
benchmark = "culane"
split = "test"

[model]
name = "enet"

[predict]
list = "list/test.txt"
batch_size = 4

[evaluate]
args = ["--gt", "{data}/", "--pred", "{pred}/", "--split-dir", "{data}/list/test_split"]

[protocol]
scorer = "official"
lane_width = 30
image_size = [590, 1640]
iou_thresholds = [0.5]

[published]
total_f1 = 74.24
normal = 90.12
night = 68.67
cross_fp = 1934

[tolerance]
default = 0.1
cross_fp = 20
"""


def _recipe(folder: Path, name: str) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(RECIPE, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def culane(tmp_path_factory):
    """A synthetic CULane test split (3 frames) and an original-format ENet checkpoint (random weights)."""
    base = tmp_path_factory.mktemp("reproduce")
    root = base / "CULane"
    assert main(["synth", "culane", str(root), "--splits", "test=3", "--seed", "3", "--no-progress"]) == 0
    torch.manual_seed(0)
    state = build_model("enet").state_dict()  # the original key layout (tests/test_models.py checks it)
    checkpoint = base / "net_0001.pth"
    torch.save(state, checkpoint)  # what train_culane.py saves: a bare state dict
    return root, checkpoint


def _run(recipe: Path, root: Path, checkpoint: Path, out: Path, *extra: str) -> int:
    return main(["reproduce", str(recipe), "--data", str(root), "--checkpoint", str(checkpoint), "--out", str(out),
                 "--warmup", "0", "--latency-runs", "2", "--threads", "1", "--no-progress", *extra])


def _table(text: str) -> dict[str, list[str]]:
    """The table's rows by their first cell."""
    rows = {}
    for line in text.splitlines():
        cells = line.split()
        if len(cells) >= 4 and cells[0] in ("Total", "Normal", "Night", "Cross", "protocol"):
            rows[cells[0]] = cells[1:]
    return rows


def test_reproduce_culane_end_to_end(culane, tmp_path, capsys, monkeypatch):
    root, checkpoint = culane
    out = tmp_path / "out"
    recipe = _recipe(tmp_path, "enet-synth")
    assert _run(recipe, root, checkpoint, out) == lib.EXIT_MISSED  # a random model misses the paper's row
    text = capsys.readouterr().out
    rows = _table(text)
    evaluation = json.loads((out / "evaluation.json").read_text())
    groups = evaluation["metrics"]["groups"]
    f1 = {k: 100 * groups[k]["0.5"]["f1"] if groups[k]["0.5"]["tp"] else 0.0 for k in groups}
    # published, reproduced (from the evaluator's own document), difference, tolerance, verdict
    assert rows["Total"] == ["74.24", f"{f1['total']:.2f}", f"{f1['total'] - 74.24:+.2f}", "±0.10", "MISS"]
    assert rows["Normal"][:2] == ["90.12", f"{f1['normal']:.2f}"] and rows["Normal"][-1] == "MISS"
    # the synthetic split has no cross or night frames: nothing reproduced, a miss
    assert rows["Cross"] == ["1934", "-", "-", "±20", "MISS"]
    assert "0 of 4 cells within tolerance; predicted now" in text
    # kept predictions: one .lines.txt per listed image, and the record of what made them
    listed = [line.strip().lstrip("/") for line in (root / "list" / "test.txt").read_text().splitlines()]
    for entry in listed:
        assert (out / "predictions" / entry).with_suffix(".lines.txt").is_file()
    record = json.loads((out / "predict.json").read_text())
    assert record["frames"] == len(listed) and record["checkpoint_sha256"] == lib.file_sha256(checkpoint)
    assert set(record["latency"]["stages"]) == {"network", "decode + write"} and record["latency"]["batch"] == 1
    assert re.search(r"latency: network median [\d.]+ ms, p90 [\d.]+ ms; decode \+ write median", text)
    # the fingerprint in the table is the one `lanebench evaluate --json` writes for these predictions
    ev_json = tmp_path / "evaluate.json"
    assert main(["evaluate", "culane", "--gt", f"{root}/", "--pred", f"{out / 'predictions'}/", "--split-dir",
                 str(root / "list" / "test_split"), "--json", str(ev_json)]) == 0
    capsys.readouterr()
    fingerprint = json.loads(ev_json.read_text())["protocol"]["fingerprint"]
    assert rows["protocol"][:3] == [fingerprint, fingerprint, "same"]
    assert evaluation["protocol"]["fingerprint"] == fingerprint
    assert json.loads((out / "reproduce.json").read_text())["protocol"]["reproduced"]["fingerprint"] == fingerprint

    # a second run scores the kept predictions: predicting would fail here
    def no_predicting(*args, **kwargs):
        raise AssertionError("predicted again")

    monkeypatch.setattr(lib, "run_predictions", no_predicting)
    stamps = {p: p.stat().st_mtime_ns for p in (out / "predictions").rglob("*.lines.txt")}
    assert _run(recipe, root, checkpoint, out) == lib.EXIT_MISSED
    again = capsys.readouterr().out
    assert "kept predictions scored again (not predicted)" in again and _table(again) == rows
    assert {p: p.stat().st_mtime_ns for p in (out / "predictions").rglob("*.lines.txt")} == stamps
    # a recipe that differs only in its published row reuses them too, and passes where its cells hold
    matching = tmp_path / "matching.toml"
    matching.write_text(recipe.read_text().replace("total_f1 = 74.24", f"total_f1 = {f1['total'] + 0.05:.4f}")
                        .replace("normal = 90.12\nnight = 68.67\ncross_fp = 1934\n", "")
                        .replace("cross_fp = 20\n", ""), encoding="utf-8")
    assert _run(matching, root, checkpoint, out) == 0
    assert "1 of 1 cells within tolerance" in capsys.readouterr().out
    # the same cells under a protocol the run did not use (lane width 15): the protocols differ, exit 3
    other = tmp_path / "width15.toml"
    other.write_text(matching.read_text().replace("lane_width = 30", "lane_width = 15"), encoding="utf-8")
    assert _run(other, root, checkpoint, out) == lib.EXIT_MISSED
    mixed = capsys.readouterr().out
    assert "differs in lane_width: published 15, reproduced 30" in mixed
    assert "1 of 1 cells within tolerance, protocols differ" in mixed
    # another checkpoint: predicted anew
    monkeypatch.undo()
    torch.manual_seed(1)
    second = tmp_path / "net_0002.pth"
    torch.save(build_model("enet").state_dict(), second)
    assert lib.kept_predictions(out, lib.load_recipe(recipe), lib.file_sha256(second), data=root) is None
    assert lib.kept_predictions(out, lib.load_recipe(recipe), lib.file_sha256(checkpoint), data=root) is not None
    # the same out folder, recipe and checkpoint on another --data folder: its frames are predicted anew
    assert lib.kept_predictions(out, lib.load_recipe(recipe), lib.file_sha256(checkpoint), data=tmp_path) is None


def _lanebench_checkpoint(path: Path, model_name: str, state: dict) -> Path:
    """A checkpoint as ``lanebench train`` writes it (the entries inference reads)."""
    from lanebench.baselines.laneaf.config import TrainConfig
    from lanebench.baselines.laneaf.registry import CHECKPOINT_FORMAT
    from lanebench.geometry import get_geometry

    cfg = TrainConfig()
    cfg.model.name = model_name
    torch.save({"format": CHECKPOINT_FORMAT, "config": cfg.to_dict(), "model_name": model_name, "model_options": {},
                "geometry": get_geometry("laneaf-culane").to_dict(), "model": state, "epoch": 3}, path)
    return path


def test_reproduce_takes_lanebench_checkpoints(culane, tmp_path, capsys):
    """The same weights in a lanebench checkpoint give the same predictions, byte for byte."""
    root, original = culane
    recipe = _recipe(tmp_path, "enet-synth")
    ckpt = _lanebench_checkpoint(tmp_path / "best.pt", "enet", torch.load(original, weights_only=True))
    assert _run(recipe, root, original, tmp_path / "a", "--latency-runs", "0") == lib.EXIT_MISSED
    assert _run(recipe, root, ckpt, tmp_path / "b", "--latency-runs", "0") == lib.EXIT_MISSED
    assert "predicted now" in capsys.readouterr().out
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a" / "predictions").rglob("*.lines.txt"))
    assert files and files == sorted(p.relative_to(tmp_path / "b") for p in (tmp_path / "b").rglob("*.lines.txt"))
    assert all((tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes() for f in files)


def test_reproduce_names_the_recipe_that_fits(culane, tmp_path, capsys):
    root, _ = culane
    erfnet = tmp_path / "net_0040.pth"
    torch.save(build_model("erfnet").state_dict(), erfnet)
    assert _run(_recipe(tmp_path, "enet-synth"), root, erfnet, tmp_path / "out") == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "torch thread" in err[0]  # the thread line, then one error line
    assert re.fullmatch(r"lanebench reproduce: error: .*net_0040\.pth: weights of another architecture than 'enet': "
                        r"keys \d+ missing \(init\.conv\.weight, .*\); \d+ unexpected \(encoder\..*\) "
                        r"\(recipe enet-synth\); it fits recipe laneaf-erfnet-culane", err[1])
    small = _lanebench_checkpoint(tmp_path / "last.pt", "enet-small", build_model("enet-small").state_dict())
    assert _run(_recipe(tmp_path, "enet-synth"), root, small, tmp_path / "out") == 1
    err = capsys.readouterr().err
    assert "last.pt: weights of another architecture than 'enet': keys " in err and "of another shape" in err
    assert err.rstrip().endswith("; the checkpoint holds model 'enet-small'; no shipped recipe fits it (lanebench "
                                 "reproduce --list)")
    junk = tmp_path / "net_0001.pth"
    junk.write_bytes(b"not a checkpoint at all")
    assert _run(_recipe(tmp_path, "enet-synth"), root, junk, tmp_path / "out") == 1
    assert "net_0001.pth: not a lanebench or LaneAF checkpoint" in capsys.readouterr().err


@pytest.mark.parametrize("name", sorted(lib.shipped_recipes()))
def test_shipped_recipes_are_the_papers_rows(name):
    recipe = lib.load_recipe(name)
    table = json.loads((PAPER_TABLES / f"laneaf_{recipe.benchmark}.json").read_text())
    method = re.search(r"LaneAF \(([^)]+)\)", recipe.title).group(0)
    row = next(r["metrics"] for r in table["runs"] if r["method"] == method)
    assert recipe.published == {k: v for k, v in row.items() if k != "macs_g" and v is not None}
    assert all(recipe.tolerance_of(k) > 0 for k in recipe.published)
    if recipe.published_metrics:  # LLAMAS: the counts give the published F1, precision and recall
        tp, fp, fn = (recipe.published_metrics[f"thresholds.0.{k}"] for k in ("TP", "FP", "FN"))
        assert round(100 * 2 * tp / (2 * tp + fp + fn), 2) == recipe.published["f1"]
        assert round(100 * tp / (tp + fp), 2) == recipe.published["precision"]
        assert round(100 * tp / (tp + fn), 2) == recipe.published["recall"]


@pytest.mark.parametrize("name", sorted(lib.shipped_recipes()))
def test_shipped_recipes_score_on_their_benchmark_under_the_stated_protocol(name, tmp_path, capsys):
    """Each shipped recipe's evaluate step on a synthetic set of its benchmark, the ground truth written as
    predictions by the converter's own hook: its arguments are the evaluator's, its cells are found, and the
    protocol it states is the one the run records (same fingerprint)."""
    from lanebench.benchmarks import hook

    recipe = lib.load_recipe(name)
    root, out = tmp_path / "data", tmp_path / "out"
    assert main(["synth", recipe.benchmark, str(root), "--splits", f"{recipe.split}=2", "--no-progress"]) == 0
    frames = list(hook(recipe.benchmark, "converter", "read_dataset")(root, split=recipe.split))
    hook(recipe.benchmark, "converter", "write_prediction_files")(frames, out / "predictions", gt_frames=frames)
    document, _, _ = lib.evaluate_predictions(recipe, str(root), out)
    cells, published, reproduced = lib.compare(recipe, document)
    assert published.fingerprint == reproduced.fingerprint == document["protocol"]["fingerprint"]
    headline = cells[0]  # total F1 / F1 first in every recipe; the ground truth scores high on its own frames
    assert headline.reproduced is not None and headline.reproduced > 90 and not headline.ok


def test_reproduce_list(capsys):
    assert main(["reproduce", "--list"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in lib.shipped_recipes()) and "LaneAF (DLA-34), TuSimple test" in out


@pytest.mark.parametrize("change, message", [
    (("[tolerance]", "[tolerances]"), r"unknown section \[tolerances\]"),
    (("normal = 90.12", "normal_f1 = 90.12"), r"\[published\] normal_f1: not a CULane table column"),
    (("night = 68.67", "night = \"68\""), r"\[published\] night must be a finite number"),
    (('name = "enet"', 'name = "enet"\nconfig = "culane_dla34"'), r"\[model\] needs either config"),
    (('"{pred}/", ', ""), r"\[evaluate\] args never name the predictions"),
])
def test_bad_recipes_are_one_line_naming_the_file(tmp_path, change, message):
    path = _recipe(tmp_path, "bad")
    path.write_text(path.read_text().replace(*change), encoding="utf-8")
    with pytest.raises(LaneFormatError, match=rf"^{re.escape(str(path))}: {message}"):
        lib.load_recipe(path)


def test_latency_protocol_synchronises_before_every_clock_read(monkeypatch):
    calls = []
    clock = iter(range(10_000))
    monkeypatch.setattr(latency, "sync", lambda device: calls.append("sync"))
    monkeypatch.setattr(latency.time, "perf_counter", lambda: (calls.append("clock"), next(clock) / 1000)[1])
    report = latency.time_stages([("network", lambda x: x + 1), ("decode + write", lambda y: y)],
                                 torch.zeros(1, 3, 4, 6), warmup=2, runs=5)
    # every clock read follows a synchronisation: sync, clock (start), sync, clock (stop) per stage and iteration
    assert calls == ["sync", "clock"] * (2 * 2 * (2 + 5))
    assert [len(s.times_ms) for s in report.stages] == [5, 5] and report.stage("network").median == pytest.approx(1.0)
    assert report.input_size == (4, 6) and report.batch == 1 and report.precision == "float32"
    assert report.threads == torch.get_num_threads() and report.device_name
    d = report.to_dict()
    assert d["stages"]["network"]["p90_ms"] == pytest.approx(1.0) and d["synchronised"] is True


def test_latency_median_and_p90():
    stage = latency.StageTimes("network", (5.0, 1.0, 3.0, 2.0, 4.0, 100.0, 6.0, 7.0, 8.0, 9.0))
    assert stage.median == 5.5 and stage.p90 == pytest.approx(18.1)  # numpy's linear interpolation: 9 + 0.1 * 91
    with pytest.raises(ValueError, match="runs >= 1"):
        latency.time_stages([("network", lambda x: x)], torch.zeros(1, 3, 2, 2), runs=0)
