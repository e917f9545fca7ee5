"""``lanebench demo``: the quick demo run end to end in a temporary folder, every artefact checked, and the work
folder rules (reuse on the same options, refusal on others or on a folder the demo did not make)."""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import json
import math

import cv2
import pytest

from lanebench.app import demo
from lanebench.commands import demo as demo_command
from lanebench.evaluators.culane import CATEGORIES
from lanebench.index import iter_index


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    """``lanebench demo ARGV`` (the command is not in lanebench.cli.COMMANDS yet): exit code, stdout, stderr."""
    parser = argparse.ArgumentParser(prog="lanebench")
    demo_command.add_parser(parser.add_subparsers())
    args = parser.parse_args(["demo", *argv])
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = args.func(args)
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """One quick demo run: (work folder, exit code, stdout)."""
    wd = tmp_path_factory.mktemp("demo") / "work"
    rc, out, err = run_cli(["--workdir", str(wd), "--quick", "--no-progress", "--threads", "1"])
    assert rc == 0, err
    return wd, out


def test_quick_demo_writes_every_artefact(quick):
    wd, _ = quick
    sizes = demo.split_sizes(demo.QUICK_FRAMES)
    data = wd / "dataset"
    for stem in ("test0_normal", "test1_crowd", "test2_hlight", "test3_shadow", "test4_noline", "test5_arrow",
                 "test6_curve", "test7_cross", "test8_night"):
        assert (data / "list" / "test_split" / f"{stem}.txt").read_text().strip(), stem  # every category has frames
    for split, n in sizes.items():
        assert len(list(iter_index(wd / "index" / f"{split}.jsonl"))) == n
        manifest = json.loads((wd / "cache" / split / "manifest.json").read_text())
        assert manifest["complete"] and len(manifest["frames"]) == n
    run = wd / "run"
    for name in ("config.json", "metrics.jsonl", "checkpoints/last.pt", "checkpoints/best.pt"):
        assert (run / name).is_file(), name
    assert json.loads((run / "config.json").read_text())["optim"]["epochs"] == demo.QUICK_EPOCHS
    epochs = [json.loads(r) for r in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in epochs if r["event"] == "epoch"] == list(range(1, demo.QUICK_EPOCHS + 1))
    test_images = [f.image_path for f in iter_index(wd / "index" / "test.jsonl")]
    predicted = sorted(p.relative_to(wd / "predictions").as_posix() for p in (wd / "predictions").rglob("*.lines.txt"))
    assert predicted == sorted(p[: -len(".jpg")] + ".lines.txt" for p in test_images)
    for name in ("culane.json", "per_frame.jsonl", "evaluation.txt", "table.md", "fields.npz"):
        assert (wd / "results" / name).is_file(), name
    assert len((wd / "results" / "per_frame.jsonl").read_text().splitlines()) == len(test_images)


def test_quick_demo_pictures(quick):
    wd, _ = quick
    pics = wd / "pictures"
    worst = sorted((pics / "worst").glob("*.png"))
    assert len(worst) == demo.WORST_FRAMES
    for p in worst:
        assert cv2.imread(str(p)).shape == (590, 1640, 3)
    grid = cv2.imread(str(pics / "worst_frames.png"))
    assert grid.shape[1] == 2 * 820 + 4 and grid.shape[0] > 3 * 200  # 6 tiles, 2 per row
    if importlib.util.find_spec("matplotlib") is None:
        assert not (pics / "fields_predicted.png").exists()
    else:
        for name in ("fields_predicted.png", "fields_target.png"):
            img = cv2.imread(str(pics / name))
            assert img is not None and img.shape[0] > 200 and img.shape[1] > 800, name


def test_quick_demo_results_hold_every_category_iou_05_and_mf1(quick):
    wd, _ = quick
    doc = json.loads((wd / "results" / "culane.json").read_text())
    m = doc["metrics"]
    assert doc["benchmark"] == "culane" and doc["macs_g"] > 0
    assert list(m["groups"]) == ["total", *CATEGORIES]
    assert m["thresholds"] == [0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95]
    assert set(m["mF1"]) == {"total", *CATEGORIES}
    for group, by_t in m["groups"].items():
        assert set(by_t) == {f"{t:g}" for t in m["thresholds"]}, group
        assert 0 <= (m["mF1"][group] or 0) <= 1
    # the total counts every ground-truth lane of the test split once, and the categories add up to it
    gt_lanes = sum(len(f.lanes) for f in iter_index(wd / "index" / "test.jsonl"))
    total = m["groups"]["total"]["0.5"]
    assert total["tp"] + total["fn"] == gt_lanes
    for key in ("tp", "fp", "fn"):
        assert sum(m["groups"][c]["0.5"][key] for c in CATEGORIES) == total[key]
    assert m["groups"]["cross"]["0.5"]["tp"] + m["groups"]["cross"]["0.5"]["fn"] == 0  # crossroads have no lanes


def test_quick_demo_results_record_the_protocol_evaluate_json_does(quick, tmp_path):
    """The demo's results file says how it was computed, with the fingerprint ``lanebench evaluate culane --json``
    gives the same inputs (so ``lanebench table`` can put the demo beside evaluator files)."""
    from lanebench.cli import main

    wd, _ = quick
    doc = json.loads((wd / "results" / "culane.json").read_text())
    out = tmp_path / "eval.json"
    with contextlib.redirect_stdout(io.StringIO()):
        # the C++'s folder rule: list entries without a leading '/' need the folders' trailing one (demo._folder)
        main(["evaluate", "culane", "--gt", f"{wd / 'dataset'}/", "--pred", f"{wd / 'predictions'}/", "--split-dir",
              str(wd / "dataset" / "list" / "test_split"), "--iou", demo.IOU_THRESHOLDS, "--json", str(out),
              "--no-progress"])
    cli = json.loads(out.read_text())
    assert doc["protocol"]["lane_width"] == 30 and doc["protocol"]["iou_thresholds"] == doc["metrics"]["thresholds"]
    assert doc["protocol"] == cli["protocol"]
    assert doc["metrics"] == cli["metrics"]


def test_quick_demo_table_is_the_papers_culane_layout(quick):
    wd, out = quick
    table = (wd / "results" / "table.md").read_text()
    header = [c.strip() for c in table.splitlines()[0].strip("|").split("|")]
    assert header == ["Method", "Total", "Normal", "Crowded", "Dazzle", "Shadow", "No line", "Arrow", "Curve",
                      "Cross", "Night", "MACs (G)"]
    row = [c.strip() for c in table.splitlines()[2].strip("|").split("|")]
    doc = json.loads((wd / "results" / "culane.json").read_text())
    f1 = doc["metrics"]["groups"]["total"]["0.5"]["f1"]
    assert row[1] == f"{0.0 if f1 is None or math.isnan(f1) else 100 * f1:.2f}"
    assert row[9] == str(doc["metrics"]["groups"]["cross"]["0.5"]["fp"])
    assert table.strip() in out  # printed too


def test_quick_demo_output_says_what_each_stage_did_and_where(quick):
    wd, out = quick
    lines = out.splitlines()
    for k, name in enumerate(demo.STAGES, start=1):
        hits = [ln for ln in lines if ln.startswith(f"[{k}/8] {name} ")]
        assert len(hits) == 1, name
        assert hits[0].endswith(" s)") and str(wd) in hits[0], hits[0]
    for epoch in range(1, demo.QUICK_EPOCHS + 1):
        assert sum(ln.startswith(f"      epoch {epoch}/{demo.QUICK_EPOCHS}: training loss ") for ln in lines) == 1
    assert "{WORKDIR}" not in out
    for folder in ("dataset/", "index/", "cache/", "run/", "predictions/", "results/culane.json", "results/table.md",
                   "pictures/"):
        assert any(ln.startswith("  ") and f"{wd}/{folder}" in ln for ln in lines), folder


def test_rerun_with_the_same_options_reuses_every_stage(quick):
    wd, _ = quick
    best = wd / "run" / "checkpoints" / "best.pt"
    before = best.stat().st_mtime_ns
    rc, out, err = run_cli(["--workdir", str(wd), "--quick", "--no-progress"])
    assert rc == 0, err
    stage_lines = [ln for ln in out.splitlines() if ln.startswith("[")]
    assert len(stage_lines) == 8 and all(ln.endswith("(reused: made by an earlier run)") for ln in stage_lines)
    assert best.stat().st_mtime_ns == before


def test_rerun_with_other_options_is_refused_without_force(quick):
    wd, _ = quick
    state = (wd / "demo.json").read_text()
    rc, out, err = run_cli(["--workdir", str(wd), "--quick", "--seed", "3", "--no-progress"])
    assert rc == 1 and out == ""
    assert "seed 0 -> 3" in err and "--force" in err
    assert (wd / "demo.json").read_text() == state and (wd / "run" / "checkpoints" / "best.pt").is_file()


def test_force_deletes_only_what_the_demo_wrote(tmp_path):
    layout = demo.DemoLayout(tmp_path)
    old = demo.DemoPlan.make(quick=True)
    demo.open_workdir(layout, old)
    (layout.dataset / "list").mkdir(parents=True)
    (layout.run).mkdir()
    (tmp_path / "notes.txt").write_text("mine")
    new = demo.DemoPlan.make(quick=True, seed=1)
    with pytest.raises(demo.DemoError, match="seed 0 -> 1"):
        demo.open_workdir(layout, new)
    state = demo.open_workdir(layout, new, force=True)
    assert state["plan"]["seed"] == 1 and state["stages"] == {}
    assert not layout.dataset.exists() and not layout.run.exists()
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_a_folder_the_demo_did_not_make_is_never_written_into(tmp_path):
    (tmp_path / "thesis.tex").write_text("keep")
    for extra in ([], ["--force"]):
        rc, out, err = run_cli(["--workdir", str(tmp_path), "--quick", *extra])
        assert rc == 1 and "not a demo folder" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["thesis.tex"]


def test_bad_options_end_in_one_error_line(tmp_path):
    rc, out, err = run_cli(["--workdir", str(tmp_path / "w"), "--frames", "20"])
    assert rc == 2 and err.startswith("lanebench demo: error: --frames 20 is too few")
    assert not (tmp_path / "w").exists()


def test_pictures_without_matplotlib_keep_the_lane_overlays_and_say_what_was_skipped(quick, tmp_path, monkeypatch):
    from lanebench.app import pictures

    def missing(what):
        raise pictures.MissingPlotDependency(f"{what} needs matplotlib, which is not installed")

    monkeypatch.setattr(pictures, "_require_matplotlib", missing)
    wd, _ = quick
    info = json.loads((wd / "demo.json").read_text())["stages"]["predict"]["info"]
    r = demo.draw_pictures(wd / "dataset", wd / "predictions", tmp_path / "pics",
                           fields_npz=wd / info["fields_npz"], cache=wd / "cache" / "test",
                           fields_image=info["fields_image"], worst=2)
    assert len(r.worst) == 2 and r.grid is not None and r.fields == ()
    assert len(r.skipped) == 1 and "matplotlib" in r.skipped[0]
    assert sorted(p.name for p in (tmp_path / "pics").iterdir()) == ["worst", "worst_frames.png"]


def test_a_second_demo_on_a_busy_folder_is_refused(tmp_path):
    fcntl = pytest.importorskip("fcntl")
    demo.open_workdir(demo.DemoLayout(tmp_path), demo.DemoPlan.make(quick=True))
    with open(tmp_path / demo.LOCK_NAME, "a+b") as fh:  # what a running demo holds
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        rc, out, err = run_cli(["--workdir", str(tmp_path), "--quick"])
    assert rc == 1 and "another lanebench demo is running" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == [demo.LOCK_NAME, "demo.json"]


def test_a_stage_whose_output_was_deleted_runs_again(quick):
    import shutil

    wd, _ = quick
    shutil.rmtree(wd / "pictures")
    rc, out, err = run_cli(["--workdir", str(wd), "--quick", "--no-progress"])
    assert rc == 0, err
    stage_lines = [ln for ln in out.splitlines() if ln.startswith("[")]
    assert [ln.endswith("(reused: made by an earlier run)") for ln in stage_lines] == [True] * 7 + [False]
    assert len(list((wd / "pictures" / "worst").glob("*.png"))) == demo.WORST_FRAMES


@pytest.mark.parametrize(("argv", "folder"), [([], "lanebench-demo"), (["--quick"], "lanebench-demo-quick")])
def test_default_work_folders_keep_quick_and_full_runs_apart(argv, folder, tmp_path, monkeypatch):
    seen = {}
    monkeypatch.setattr(demo, "run_demo", lambda workdir, plan, **kw: seen.update(workdir=workdir, plan=plan))
    monkeypatch.chdir(tmp_path)
    rc, _, err = run_cli(argv)
    assert rc == 0, err
    assert seen["workdir"] == folder and seen["plan"] == demo.DemoPlan.make(quick=bool(argv))
