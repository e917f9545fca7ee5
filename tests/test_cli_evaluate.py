"""``lanebench evaluate``: dispatch to the evaluator hooks, the shared output options, lazy imports."""

from __future__ import annotations

import argparse
import hashlib
import importlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

from lanebench.benchmarks import benchmark_names, get_benchmark
from lanebench.commands import evaluate
from lanebench.evaluation import REQUIRED_HOOKS

CASE = ("official", "cases", "tusimple")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="lanebench")
    evaluate.add_parser(p.add_subparsers(dest="command"))
    return p


def _run(argv: list[str]) -> int:
    args = _parser().parse_args(argv)
    return args.func(args)


@pytest.fixture
def case(shared_fixtures: Path) -> tuple[Path, Path]:
    root = shared_fixtures.joinpath(*CASE)
    return root / "gt.json", root / "pred" / "drop_last.json"


def _expected(shared: Path, name: str) -> dict:
    return json.loads((shared / "official" / "expected" / "tusimple" / f"{name}.json").read_text())["official"]


def test_table_and_every_output_file(case, shared_fixtures, tmp_path, capsys):
    gt, pred = case
    out = {k: tmp_path / n for k, n in (("json", "r.json"), ("csv", "r.csv"), ("pf", "pf.jsonl"), ("pfc", "pf.csv"))}
    rc = _run(["evaluate", "tusimple", "--gt", str(gt), "--pred", str(pred), "--json", str(out["json"]),
               "--csv", str(out["csv"]), "--per-frame", str(out["pf"])])
    assert rc == 0
    text = capsys.readouterr().out
    exp = _expected(shared_fixtures, "drop_last")["metrics"]
    assert "37 predicted frames" in text and repr(exp["Accuracy"]) in text and repr(exp["FP"]) in text
    doc = json.loads(out["json"].read_text())
    assert doc["benchmark"] == "tusimple" and doc["evaluator_version"] == "1"
    assert doc["parameters"] == {"pixel_thresh": 20.0, "pt_thresh": 0.85, "max_run_time": 200.0}
    assert doc["metrics"]["Accuracy"] == exp["Accuracy"] and doc["metrics"]["FP"] == exp["FP"]
    for role, path in (("gt", gt), ("pred", pred)):
        assert doc["inputs"][role]["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    header, row = out["csv"].read_text().splitlines()
    assert header.startswith("Accuracy,FP,FN,F1_rates,F1_clrnet") and float(row.split(",")[1]) == exp["FP"]
    rows = [json.loads(line) for line in out["pf"].read_text().splitlines()]
    assert len(rows) == 37 and rows[0]["matches"][0]["matched"] is True
    _run(["evaluate", "tusimple", "--gt", str(gt), "--pred", str(pred), "--per-frame", str(out["pfc"])])
    assert out["pfc"].read_text().splitlines()[0].startswith("image_path,gt_lanes,pred_lanes,acc,fp,fn")


def test_markdown_and_official_output(case, shared_fixtures, capsys):
    gt, pred = case
    _run(["evaluate", "tusimple", "--gt", str(gt), "--pred", str(pred), "--markdown"])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("| Accuracy | FP | FN |") and lines[1].startswith("|---|") and len(lines) == 3
    _run(["evaluate", "tusimple", "--gt", str(gt), "--pred", str(pred), "--official-output"])
    assert capsys.readouterr().out.strip() == _expected(shared_fixtures, "drop_last")["stdout"]


def test_max_run_time_option(shared_fixtures, capsys):
    root = shared_fixtures.joinpath(*CASE)
    argv = ["evaluate", "tusimple", "--gt", str(root / "gt.json"), "--pred", str(root / "pred" / "run_time_201.json"),
            "--official-output"]
    _run(argv)
    assert '"value":0.0' in capsys.readouterr().out
    _run([*argv, "--max-run-time", "20000"])  # LaneATT's copy
    assert '"value":0.9797297297297297' in capsys.readouterr().out


def test_rejected_submission_raises_the_official_message(shared_fixtures):
    from lanebench.evaluators.tusimple import OfficialCheckError

    root = shared_fixtures.joinpath(*CASE)
    with pytest.raises(OfficialCheckError, match=r"run_time_null\.json:1: Format of lanes error\."):
        _run(["evaluate", "tusimple", "--gt", str(root / "gt.json"),
              "--pred", str(root / "pred_errors" / "run_time_null.json")])


def test_official_output_on_a_rejected_submission_behaves_like_lane_py(shared_fixtures, capsys):
    """lane.py prints the message, then sys.exit(message): the bare message on stdout, again on stderr, status 1."""
    root = shared_fixtures.joinpath(*CASE)
    with pytest.raises(SystemExit) as info:
        _run(["evaluate", "tusimple", "--gt", str(root / "gt.json"),
              "--pred", str(root / "pred_errors" / "run_time_null.json"), "--official-output"])
    assert info.value.code == "Format of lanes error."
    assert capsys.readouterr().out == "Format of lanes error.\n"


def test_help_lists_benchmark_and_shared_options(capsys):
    with pytest.raises(SystemExit):
        _run(["evaluate", "tusimple", "--help"])
    text = capsys.readouterr().out
    for opt in ("--gt", "--pred", "--max-run-time", "--json", "--csv", "--markdown", "--per-frame"):
        assert opt in text
    with pytest.raises(SystemExit):
        _run(["evaluate", "--help"])
    listing = capsys.readouterr().out
    assert all(name in listing for name in benchmark_names("evaluator"))


def test_only_the_chosen_evaluator_is_imported(case):
    gt, pred = case
    code = (
        "import argparse, sys\n"
        "from lanebench.commands import evaluate\n"
        "p = argparse.ArgumentParser(); evaluate.add_parser(p.add_subparsers(dest='c'))\n"
        "assert not [m for m in sys.modules if m.startswith('lanebench.evaluators.')], 'imported while building'\n"
        f"a = p.parse_args(['evaluate', 'tusimple', '--gt', {str(gt)!r}, '--pred', {str(pred)!r}])\n"
        "assert a.func(a) == 0\n"
        "assert not [m for m in sys.modules if m.startswith(('lanebench.evaluators.culane', "
        "'lanebench.evaluators.llamas'))]\n"
        "assert 'torch' not in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)


@pytest.mark.parametrize("name", benchmark_names("evaluator"))
def test_registered_evaluators_implement_the_hook(name):
    """A registered evaluator whose module or a hook is missing fails here (it is not skipped)."""
    module = importlib.import_module(get_benchmark(name).evaluator)
    missing = [h for h in REQUIRED_HOOKS if not hasattr(module, h)]
    assert not missing, f"{module.__name__} lacks the hook(s) {missing}"
    assert isinstance(module.VERSION, str) and callable(module.add_arguments) and callable(module.run_cli)
    p = argparse.ArgumentParser()
    module.add_arguments(p)
    shared = {"--json", "--csv", "--markdown", "--per-frame"}
    assert not shared & {s for a in p._actions for s in a.option_strings}, "shared options belong to the command"


def test_json_sanitises_non_finite_numbers():
    assert evaluate._finite({"F": float("nan"), "x": [1.0, float("inf")], "n": 3}) == {"F": None, "x": [1.0, None],
                                                                                         "n": 3}


def test_folder_inputs_are_hashed_over_names_and_contents(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "x.txt").write_text("1")
    first = evaluate.sha256_path(str(tmp_path / "a"))
    (tmp_path / "a" / "x.txt").write_text("2")
    assert evaluate.sha256_path(str(tmp_path / "a")) != first
    assert len(first) == 64


def test_inputs_given_as_file_lists_or_known_digests(tmp_path):
    (tmp_path / "x.txt").write_text("1")
    listed = evaluate._describe_input("gt", [str(tmp_path / "x.txt"), str(tmp_path / "missing.txt")], {})
    assert listed["files"] == 2 and len(listed["sha256"]) == 64
    assert evaluate._describe_input("gt", str(tmp_path / "x.txt"), {"gt": "abc"})["sha256"] == "abc"
    assert evaluate._describe_input("gt", str(tmp_path / "x.txt"), {})["sha256"] == hashlib.sha256(b"1").hexdigest()


@pytest.mark.parametrize(("before", "after"), [
    ((700, 10, 10), (700, 10, 1000)),  # Python's defaults: full passes deferred
    ((500, 5, 5), (500, 5, 5)),  # the user's own setting: left alone
])
def test_the_command_defers_full_garbage_collections(before, after):
    """lanebench.cli.main raises the collector's third threshold where it is Python's default (a full pass walks
    every module numba/scipy/torch loaded, for nothing), and keeps a threshold the user set."""
    code = (f"import gc\nfrom lanebench import cli\ngc.set_threshold(*{before!r})\n"
            "try:\n    cli.main(['info', '--help'])\nexcept SystemExit:\n    pass\nprint(gc.get_threshold())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == str(after)
