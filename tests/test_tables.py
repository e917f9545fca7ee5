"""lanebench.app.tables and ``lanebench table``: the LaneAF paper's Tables (TuSimple, CULane, LLAMAS) reproduced from
its own numbers, seeds aggregated, best values marked, evaluator JSON read."""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import re
import statistics
from pathlib import Path

import pytest

from lanebench.app import tables
from lanebench.commands import table as table_cmd
from lanebench.errors import LaneFormatError
from lanebench.frame import Frame

DATA = Path(__file__).parent / "data" / "paper_tables"
#: The benchmarks the LaneAF paper has a table for (tests/data/paper_tables); every registered table layout is
#: exercised through the CLI by tests/test_registry.py.
BENCHMARKS = ("tusimple", "culane", "llamas")
#: the \label of each results table in laneaf.tex
TEX_LABELS = {"tusimple": "accuracy_table", "culane": "accuracy_table2", "llamas": "accuracy_table3"}


def paper_table(benchmark: str) -> tables.Table:
    doc = json.loads((DATA / f"laneaf_{benchmark}.json").read_text(encoding="utf-8"))
    return tables.build_table(tables.runs_from_document(doc, source=f"laneaf_{benchmark}.json"))


def run_cli(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="lanebench")
    table_cmd.add_parser(parser.add_subparsers())
    args = parser.parse_args(["table", *argv])
    return args.func(args)


# ------------------------------------------------------------------------------------------- the paper's tables
@pytest.mark.parametrize("benchmark", BENCHMARKS)
def test_paper_table_markdown_and_latex_layout(benchmark):
    t = paper_table(benchmark)
    assert tables.to_markdown(t) + "\n" == (DATA / f"expected_{benchmark}.md").read_text(encoding="utf-8")
    assert tables.to_latex(t) + "\n" == (DATA / f"expected_{benchmark}.tex").read_text(encoding="utf-8")


def _tex_rows(tex: str, label: str) -> tuple[list[str], list[list[str]]]:
    """Header and body cells of the tabular after ``\\label{label}`` in laneaf.tex."""
    start = tex.index(f"\\label{{{label}}}")
    body = tex[start:tex.index("\\end{tabular}", start)]
    lines = [ln.strip() for ln in body.splitlines()]
    lines = [ln for ln in lines if ln and not ln.startswith(("%", "\\rowcolor"))]
    text = " ".join(lines)
    head_text, rest = text.split("\\hline\\hline", 1)
    head = head_text.split("\\hline")[-1]
    rows = [r for r in rest.split("\\\\") if r.strip() and r.strip() != "\\hline"]
    split = [[c.strip() for c in r.replace("\\\\", "").split("&")] for r in [head, *rows]]
    return split[0], split[1:]


def _bold(cell: str) -> tuple[str, bool]:
    cell = re.sub(r"\s*\\cite\{[^}]*\}", "", cell).strip()
    m = re.fullmatch(r"\\(?:textbf|bf)\{(.*)\}", cell)
    return (m.group(1).strip(), True) if m else (cell, False)


@pytest.mark.parametrize("benchmark", BENCHMARKS)
def test_paper_numbers_and_bold_marks_equal_laneaf_tex(shared_fixtures, benchmark):
    """Every method row of the paper's table: name, number, '-' and bold mark as laneaf.tex has them."""
    tex_file = shared_fixtures.parent / "seed" / "laneaf.tex"
    if not tex_file.is_file():
        pytest.skip(f"needs the LaneAF paper source at {tex_file}")
    head, rows = _tex_rows(tex_file.read_text(encoding="utf-8"), TEX_LABELS[benchmark])
    t = paper_table(benchmark)
    assert len(head) == 1 + len(t.columns)
    assert [h.replace("($\\%$)", "(%)") for h in head[1:]] == [c.header for c in t.columns]
    assert len(rows) == len(t.rows)
    for tex_row, row in zip(rows, t.rows, strict=True):
        name, name_bold = _bold(tex_row[0])
        assert (name, name_bold) == (row.method, row.ours)
        for text, cell, col in zip(tex_row[1:], row.cells, t.columns, strict=True):
            value, bold = _bold(text)
            where = f"{row.method} / {col.header}"
            assert bold == cell.best, where
            if value == "-":
                assert cell.mean is None, where
            else:
                assert cell.mean == float(value), where
                assert cell.text(col.decimals) == value or float(cell.text(col.decimals)) == float(value), where


def test_paper_tables_have_every_layout_column():
    for benchmark in BENCHMARKS:
        t = paper_table(benchmark)
        assert [c.key for c in t.columns] == [c.key for c in tables.layout(benchmark)]
        assert all(r.runs == 1 for r in t.rows) and not t.aggregated


# ------------------------------------------------------------------------------------- seeds, best, formats
def test_seeds_are_aggregated_as_mean_and_sample_std():
    acc = [95.62, 95.41, 95.70, 95.55, 95.38, 95.66]
    fp = [0.0280, 0.0301, 0.0290, 0.0284, 0.0312, 0.0279]
    runs = [tables.Run("LaneAF", "tusimple", {"accuracy": a, "fp": f}, seed=s)
            for s, (a, f) in enumerate(zip(acc, fp, strict=True))]
    runs.append(tables.Run("SCNN", "tusimple", {"accuracy": 96.53, "fp": 0.0617}))
    t = tables.build_table(runs)
    lane, scnn = t.rows
    assert (lane.runs, scnn.runs, lane.seeds) == (6, 1, tuple(range(6)))
    cell = lane.cells[1]
    assert cell.n == 6 and math.isclose(cell.mean, statistics.fmean(acc), rel_tol=1e-15)
    assert math.isclose(cell.std, statistics.stdev(acc), rel_tol=1e-12)
    assert cell.text(2) == f"{statistics.fmean(acc):.2f} ± {statistics.stdev(acc):.2f}"
    assert scnn.cells[1].best and not cell.best  # higher accuracy is better
    assert lane.cells[2].best and not scnn.cells[2].best  # lower FP is better
    md = tables.to_markdown(t)
    assert md.splitlines()[0].split("|")[2].strip() == "Runs"
    assert [c.strip() for c in md.splitlines()[2].split("|")[1:4]] == ["LaneAF", "6", "-"]
    assert "mean ± sample standard deviation" in md
    assert "$\\pm$" in tables.to_latex(t)


def test_same_seed_twice_is_refused():
    runs = [tables.Run("A", "llamas", {"f1": 90.0}, seed=1, source="a.json"),
            tables.Run("A", "llamas", {"f1": 91.0}, seed=1, source="b.json")]
    with pytest.raises(ValueError, match=r"two runs with seed 1 \(a.json and b.json\)"):
        tables.build_table(runs)


def test_best_direction_ties_and_lonely_values():
    runs = [tables.Run("A", "culane", {"total_f1": 75.004, "cross_fp": 1200, "normal": 90.0}),
            tables.Run("B", "culane", {"total_f1": 74.996, "cross_fp": 1100}),
            tables.Run("C", "culane", {"total_f1": 70.0, "cross_fp": 1100})]
    t = tables.build_table(runs)
    col = {c.key: j for j, c in enumerate(t.columns)}
    best = {r.method: {k for k, j in col.items() if r.cells[j].best} for r in t.rows}
    # 75.004 and 74.996 both print 75.00: both best; lower Cross FP is better (a tie: both);
    # "normal" has one value only: nothing is marked
    assert best == {"A": {"total_f1"}, "B": {"total_f1", "cross_fp"}, "C": {"cross_fp"}}
    assert not any(r.cells[col["normal"]].best for r in t.rows)
    assert all(not c.best for r in tables.build_table(runs, mark_best=False).rows for c in r.cells)


def test_csv_values_std_columns_and_best_flags():
    runs = [tables.Run("LaneAF", "llamas", {"f1": f, "precision": 96.0, "recall": 95.0}, seed=s)
            for s, f in enumerate([96.0, 96.2])]
    runs.append(tables.Run("LaneATT", "llamas", {"f1": 93.5, "precision": 96.9}))
    rows = list(csv.DictReader(io.StringIO(tables.to_csv(tables.build_table(runs)))))
    assert list(rows[0]) == ["method", "runs", "f1", "f1_std", "precision", "precision_std", "recall",
                             "recall_std", "best"]
    assert rows[0]["runs"] == "2" and float(rows[0]["f1"]) == pytest.approx(96.1, abs=1e-12)
    assert float(rows[0]["f1_std"]) == pytest.approx(statistics.stdev([96.0, 96.2]), abs=1e-12)
    assert (rows[0]["best"], rows[1]["best"]) == ("f1", "precision")  # recall: one value only
    assert rows[1]["recall"] == "" and rows[1]["f1_std"] == ""


def test_latex_escapes_method_names_and_marks_ours():
    runs = [tables.Run("R&D_net 50%", "llamas", {"f1": 1.0}), tables.Run("Ours", "llamas", {"f1": 2.0}, ours=True)]
    tex = tables.to_latex(tables.build_table(runs, caption="A & B"), label="tab:x")
    assert "R\\&D\\_net 50\\% & 1.00 & - & - \\\\" in tex
    assert "\\textbf{Ours} & \\textbf{2.00} & - & - \\\\" in tex
    assert "\\caption{A \\& B}" in tex and "\\label{tab:x}" in tex
    assert tex.count("\\toprule") == tex.count("\\midrule") == tex.count("\\bottomrule") == 1


def test_markdown_escapes_pipes():
    md = tables.to_markdown(tables.build_table([tables.Run("a|b", "llamas", {"f1": 1.0})]))
    assert "| a\\|b " in md


def test_bad_runs_and_documents():
    with pytest.raises(ValueError, match="unknown culane metric"):
        tables.Run("A", "culane", {"total": 70.0})
    with pytest.raises(ValueError, match="finite number or null"):
        tables.Run("A", "culane", {"total_f1": float("nan")})
    with pytest.raises(LaneFormatError, match=r"^x.json: the file does not say which benchmark"):
        tables.runs_from_document({"metrics": {}}, source="x.json")
    with pytest.raises(LaneFormatError, match=r"^x.json: holds culane results, not llamas"):
        tables.runs_from_document({"benchmark": "culane", "metrics": {}}, benchmark="llamas", source="x.json")
    with pytest.raises(LaneFormatError, match=r"^x.json: run 2: no 'metrics' object"):
        tables.runs_from_document({"benchmark": "llamas", "runs": [{"method": "a", "metrics": {}},
                                                                   {"method": "b"}]}, source="x.json")
    with pytest.raises(LaneFormatError, match="no method name"):
        tables.runs_from_document({"benchmark": "llamas", "metrics": {}}, source="x.json")
    with pytest.raises(ValueError, match="cannot go into a culane table"):
        tables.build_table([tables.Run("A", "llamas", {})], "culane")


# ------------------------------------------------------------------------------------- evaluator results
def _json_roundtrip(metrics: dict) -> dict:
    return json.loads(json.dumps(metrics))  # NaN survives as NaN in Python's json


def test_culane_evaluator_metrics():
    from lanebench.evaluators import culane

    lane = [(600.0 + 2 * k, 590.0 - 10 * k) for k in range(20)]
    other = [(1000.0 - 3 * k, 590.0 - 10 * k) for k in range(20)]
    far = [(100.0, 500.0), (120.0, 300.0)]
    gt = [Frame("n1.jpg", (590, 1640), [lane, other], attrs={"category": "normal"}),
          Frame("c1.jpg", (590, 1640), [], attrs={"category": "cross"}),
          Frame("s1.jpg", (590, 1640), [lane], attrs={"category": "shadow"})]
    pred = [Frame("n1.jpg", (590, 1640), [lane, far]), Frame("c1.jpg", (590, 1640), [lane, far, other]),
            Frame("s1.jpg", (590, 1640), [far])]
    res = culane.evaluate(gt, pred, iou_thresholds="0.5,0.75")
    doc = {"benchmark": "culane", "evaluator": "lanebench.evaluators.culane", "metrics": _json_roundtrip(
        res.metrics())}
    (r,) = tables.runs_from_document(doc, method="X")
    assert r.metrics["total_f1"] == pytest.approx(100 * res.f1("total", 0.5), abs=1e-12)
    assert r.metrics["normal"] == pytest.approx(100 * res.f1("normal", 0.5), abs=1e-12)
    assert r.metrics["cross_fp"] == res.get("cross", 0.5).fp == 3
    assert math.isnan(res.f1("shadow", 0.5)) and r.metrics["shadow"] == 0.0  # the C++'s -nan (no TP) counts as 0
    assert "crowded" not in r.metrics  # a category that was not evaluated prints as '-'
    (r75,) = tables.runs_from_document(doc, method="X", iou=0.75)
    assert r75.metrics["total_f1"] == pytest.approx(100 * _finite0(res.f1("total", 0.75)), abs=1e-12)
    with pytest.raises(LaneFormatError, match=r"no CULane results at IoU 0.9; the file has 0.5, 0.75"):
        tables.runs_from_document(doc, method="X", iou=0.9)
    none = dict(doc, metrics=json.loads(json.dumps(res.metrics()).replace("NaN", "null")))
    assert tables.runs_from_document(none, method="X")[0].metrics["shadow"] == 0.0  # NaN written as null


def _finite0(v: float) -> float:
    return v if math.isfinite(v) else 0.0


def test_tusimple_evaluator_metrics():
    from lanebench.evaluators import tusimple

    rows = [240, 250, 260, 270]
    gt = [Frame("a.jpg", (720, 1280), [[(10, y) for y in rows], [(400, y) for y in rows]],
                attrs={"h_samples": rows})]
    pred = [Frame("a.jpg", (720, 1280), [[(13, y) for y in rows], [(900, y) for y in rows],
                                         [(1100, y) for y in rows]], attrs={"run_time": 5.0})]
    res = tusimple.evaluate(gt, pred)
    doc = {"benchmark": "tusimple", "metrics": _json_roundtrip(res.metrics())}
    (r,) = tables.runs_from_document(doc, method="X")
    assert (r.metrics["fp"], r.metrics["fn"]) == (res.fp, res.fn) == (2 / 3, 0.5)
    assert r.metrics["accuracy"] == pytest.approx(100 * res.accuracy)
    assert r.metrics["f1"] == pytest.approx(100 * res.f1_rates)
    (c,) = tables.runs_from_document(doc, method="X", tusimple_f1="clrnet")
    assert c.metrics["f1"] == pytest.approx(100 * res.f1_clrnet) and res.f1_clrnet != res.f1_rates


def test_llamas_evaluator_metrics():
    from lanebench.evaluators.llamas_f1 import F1Result, FrameScore

    res = F1Result((0.5, 0.75), (FrameScore("s/1", 3, 4, (2, 1)), FrameScore("s/2", 1, 0, (0, 0))))
    doc = {"benchmark": "llamas", "metrics": _json_roundtrip(res.metrics())}
    (r,) = tables.runs_from_document(doc, method="X")
    assert r.metrics == pytest.approx({"precision": 100 * 2 / 4, "recall": 100 * 2 / 4, "f1": 50.0})
    (r75,) = tables.runs_from_document(doc, method="X", iou=0.75)
    assert r75.metrics["precision"] == pytest.approx(25.0)
    seg = {"benchmark": "llamas", "metrics": {"metric": "segmentation", "auc": 0.5}}
    with pytest.raises(LaneFormatError, match="has no lane F1"):
        tables.runs_from_document(seg, method="X")


# ------------------------------------------------------------------------------------- the command
def _evaluator_doc(path: Path, f1: float, seed: int | None = None) -> Path:
    doc = {"lanebench_version": "0", "benchmark": "llamas", "evaluator": "lanebench.evaluators.llamas",
           "metrics": {"benchmark": "llamas", "metric": "f1",
                       "thresholds": [{"iou": 0.5, "TP": 1, "FP": 0, "FN": 0, "Precision": f1, "Recall": f1,
                                       "F1": f1}]}}
    if seed is not None:
        doc["seed"] = seed
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


def test_cli_names_globs_seeds_macs_and_format_from_suffix(tmp_path, capsys):
    for s, f1 in enumerate([0.97, 0.99, 0.98]):
        _evaluator_doc(tmp_path / f"seed{s}" / "llamas.json", f1)
    paper = DATA / "laneaf_llamas.json"
    out = tmp_path / "t.csv"
    assert run_cli([f"mine={tmp_path}/seed*/llamas.json", str(paper), "--ours", "mine", "--out", str(out)]) == 0
    assert "wrote the llamas table (6 methods, 8 runs, csv)" in capsys.readouterr().out
    rows = {r["method"]: r for r in csv.DictReader(io.StringIO(out.read_text(encoding="utf-8")))}
    assert rows["mine"]["runs"] == "3" and float(rows["mine"]["f1"]) == pytest.approx(98.0)
    assert float(rows["mine"]["f1_std"]) == pytest.approx(1.0)
    assert rows["LaneAF (DLA-34)"]["best"] == "" and rows["mine"]["best"] == "f1;precision;recall"
    assert run_cli([str(tmp_path / "seed0" / "llamas.json"), "--benchmark", "llamas"]) == 0
    md = capsys.readouterr().out
    assert md.splitlines()[2].startswith("| llamas ") and "97.00" in md  # file name as the method name
    # TuSimple paper numbers with MACs given on the command line and LaTeX output
    doc = tmp_path / "tu.json"
    doc.write_text(json.dumps({"benchmark": "tusimple", "method": "M", "metrics": {"f1": 90.0}}), encoding="utf-8")
    assert run_cli([str(doc), "--macs", "M=12.5", "--format", "latex"]) == 0
    assert "M & 90.00 & - & - & - & 12.5 \\\\" in capsys.readouterr().out


def test_cli_errors(tmp_path, capsys):
    a = _evaluator_doc(tmp_path / "a.json", 0.9)
    assert run_cli([str(a), f"x={a}"]) == 2
    assert "is given twice" in capsys.readouterr().err
    assert run_cli([str(a), str(DATA / "laneaf_culane.json")]) == 2
    assert "several benchmarks (culane, llamas)" in capsys.readouterr().err
    assert run_cli([str(a), "--macs", "nobody=3"]) == 2
    assert "name no method of the table: nobody" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text('{"benchmark": "llamas",\n "metrics": {"f1": 1,}}', encoding="utf-8")
    with pytest.raises(LaneFormatError, match=r"bad.json:2: invalid JSON"):
        run_cli([str(bad)])
    bad.write_text("[" * 200_000, encoding="utf-8")  # a RecursionError traceback before
    with pytest.raises(LaneFormatError, match=r"bad.json: JSON nested too deeply"):
        run_cli([str(bad)])
    with pytest.raises(FileNotFoundError, match="no results file matches"):
        run_cli([f"x={tmp_path}/nothing*.json"])
    assert table_cmd.split_name(f"x={a}") == ("x", str(a))
