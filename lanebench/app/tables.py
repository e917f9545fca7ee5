"""Paper-style result tables: results of several methods (and seeds) -> one table -> Markdown, CSV or LaTeX.

The layouts are those of the LaneAF paper's results tables (Abualsaud et al., 2021: "LaneAF results on the
TuSimple / CULane / LLAMAS benchmark"), which most lane-detection papers share:

* **TuSimple**: Method, F1 (%), Acc (%), FP, FN, MACs (G);
* **CULane**: Method, Total, Normal, Crowded, Dazzle, Shadow, No line, Arrow, Curve, Cross (a false-positive
  count: the category has no lanes), Night, MACs (G);
* **LLAMAS**: Method, F1 (%), Prec (%), Recall (%).

The layouts live in the benchmark registry (:mod:`lanebench.benchmarks`: a spec's ``table_columns``, see
:func:`layout`) and the evaluator of each benchmark turns its ``metrics()`` into table numbers (its
``table_metrics`` hook, see :func:`evaluator_metrics`).  Numbers are held in the units the papers print (each
column's key, header, direction and decimals): percentages for F1, accuracy, precision and recall, rates for the
TuSimple FP and FN, a count for the CULane Cross column, giga-MACs.  A *run* (:class:`Run`) is one method's
numbers on one benchmark; runs of the same method (several seeds) are aggregated into one row as mean and sample
standard deviation (``ddof=1``).  The best value of each column is marked (bold in Markdown and LaTeX, a ``best``
list in CSV): the highest F1, accuracy, precision and recall, the lowest FP, FN, Cross FP and MACs.  Values are
compared as printed, so two values that print the same are both marked; a column with fewer than two values marks
nothing.

Two results-file schemas are read (:func:`runs_from_document`):

* the **evaluator's** ``lanebench evaluate BENCHMARK --json FILE`` (``benchmark``, ``metrics`` as the evaluator's
  ``metrics()``), optionally with ``method``, ``seed`` and ``macs_g`` added at the top level;
* a **simple** one for numbers copied from papers, values as the paper prints them::

    {"benchmark": "culane", "method": "LaneAF (DLA-34)", "seed": 0, "ours": true,
     "metrics": {"total_f1": 77.41, "normal": 91.80, ..., "cross_fp": 1360, "night": 73.03, "macs_g": 23.6}}

  or several methods in one file: ``{"benchmark": ..., "source": ..., "runs": [{"method": ..., "metrics": ...},
  ...]}``.  A metric that is absent or ``null`` prints as ``-``.

Everything here is pure: reading files is left to :mod:`lanebench.commands.table`.

Examples
--------
>>> runs = [Run("A", "llamas", {"f1": 93.46, "precision": 96.92, "recall": 90.24}),
...         Run("B", "llamas", {"f1": 96.07, "precision": 96.91, "recall": 95.26})]
>>> print(to_markdown(build_table(runs)))
| Method |    F1 (%) |  Prec (%) | Recall (%) |
| :----- | --------: | --------: | ---------: |
| A      |     93.46 | **96.92** |      90.24 |
| B      | **96.07** |     96.91 |  **95.26** |
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from lanebench.benchmarks import TableColumn, benchmark_names, get_benchmark, hook
from lanebench.errors import LaneFormatError

__all__ = [
    "FORMATS",
    "Cell",
    "Column",
    "Row",
    "Run",
    "Table",
    "build_table",
    "evaluator_metrics",
    "latex_escape",
    "layout",
    "render",
    "runs_from_document",
    "to_csv",
    "to_latex",
    "to_markdown",
]

FORMATS: tuple[str, ...] = ("markdown", "csv", "latex")

#: One metric column: ``key``, ``header``, ``better`` (``"higher"`` / ``"lower"``), ``decimals``.
Column = TableColumn


def _table_names() -> tuple[str, ...]:
    return benchmark_names("table")


def layout(benchmark: str) -> tuple[Column, ...]:
    """The columns of ``benchmark``'s table, in the paper's order (ValueError for a benchmark without one).

    >>> [c.key for c in layout("llamas")]
    ['f1', 'precision', 'recall']
    """
    return get_benchmark(benchmark, "table").table_columns


# ---------------------------------------------------------------------------------------------------------------
# runs: one method's numbers on one benchmark
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Run:
    """One method's numbers on one benchmark, in the units of its :func:`layout` (None = not reported).

    ``seed`` tells runs of one method apart (two runs of a method with the same seed are refused, so a file
    given twice is not averaged in twice); ``ours`` prints the method name in bold, as papers mark their own
    rows; ``source`` names where the numbers came from (for messages).
    """

    method: str
    benchmark: str
    metrics: Mapping[str, float | None]
    seed: int | str | None = None
    ours: bool = False
    source: str = ""

    def __post_init__(self) -> None:
        if self.benchmark not in _table_names():
            raise ValueError(f"unknown benchmark {self.benchmark!r}; choose one of {', '.join(_table_names())}")
        if not isinstance(self.method, str) or not self.method.strip():
            raise ValueError("the method name must be a non-empty string")
        keys = {c.key for c in layout(self.benchmark)}
        unknown = sorted(set(self.metrics) - keys)
        if unknown:
            raise ValueError(f"unknown {self.benchmark} metric(s) "
                             f"{', '.join(map(repr, unknown))}; the columns are {', '.join(sorted(keys))}")
        clean: dict[str, float | None] = {}
        for k, v in self.metrics.items():
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)):
                raise ValueError(f"{self.method}: metric {k!r} must be a finite number or null, "
                                 f"got {v!r}")
            clean[k] = None if v is None else float(v)
        object.__setattr__(self, "metrics", clean)


def evaluator_metrics(benchmark: str, metrics: Mapping[str, Any], *, iou: float = 0.5,
                      **options: Any) -> dict[str, float | None] | None:
    """The table numbers of an evaluator's ``metrics()`` (as ``lanebench evaluate --json`` writes them), or None
    when ``metrics`` is not in that evaluator's shape: the benchmark's ``table_metrics`` hook.

    Parameters
    ----------
    benchmark:
        A registered benchmark with a table.
    metrics:
        The evaluator's ``metrics()``.
    iou:
        The IoU threshold to read (benchmarks scored at IoU thresholds).
    options:
        The benchmarks' own table options (``BenchmarkSpec.table_options``, e.g. ``tusimple_f1="clrnet"``);
        each evaluator takes its own and ignores the others.

    Raises
    ------
    ValueError
        When the shape is right but the numbers asked for are not there (an IoU threshold that was not
        evaluated, a LLAMAS regression or segmentation result).

    Examples
    --------
    >>> m = {"Accuracy": 0.75, "FP": 0.028, "FN": 0.0418, "F1_rates": 0.5, "F1_clrnet": 0.25}
    >>> evaluator_metrics("tusimple", m)
    {'f1': 50.0, 'accuracy': 75.0, 'fp': 0.028, 'fn': 0.0418}
    """
    layout(benchmark)  # ValueError for a benchmark without a table
    return hook(benchmark, "evaluator", "table_metrics")(metrics, iou=iou, **options)


def _one_run(doc: Mapping[str, Any], benchmark: str, *, method: str | None, default_method: str | None,
             iou: float, options: Mapping[str, Any], defaults: Mapping[str, Any]) -> Run:
    """One run of a document; ``ValueError`` with the reason (the caller adds the file)."""
    metrics = doc.get("metrics")
    if not isinstance(metrics, Mapping):
        raise ValueError("no 'metrics' object (see lanebench.app.tables for the results schema)")
    values = evaluator_metrics(benchmark, metrics, iou=iou, **options)
    if values is None:
        values = dict(metrics)
    if doc.get("macs_g") is not None:
        values["macs_g"] = doc["macs_g"]
    name = method or doc.get("method") or defaults.get("method") or default_method
    if not name:
        raise ValueError("no method name (add \"method\" to the file or give NAME=FILE)")
    seed = doc.get("seed", defaults.get("seed"))
    return Run(str(name), benchmark, values, seed=seed, ours=bool(doc.get("ours", defaults.get("ours", False))))


def runs_from_document(doc: Any, *, benchmark: str | None = None, method: str | None = None,
                       default_method: str | None = None, source: str = "<results>", iou: float = 0.5,
                       **options: Any) -> list[Run]:
    """The runs of one results document (the parsed JSON of a results file).

    Parameters
    ----------
    doc:
        An evaluator ``--json`` document, a simple-schema run, or a simple-schema ``{"runs": [...]}`` table (see
        the module docstring).
    benchmark:
        Required when the document does not say; must agree with it when it does.
    method:
        The method name, overriding the document's ``method`` (not allowed for a document of several runs).
    default_method:
        The method name when neither ``method`` nor the document gives one.
    source:
        The file name, for messages and :attr:`Run.source`.
    iou, options:
        Passed to :func:`evaluator_metrics` (``options``: the benchmarks' own table options).

    Raises
    ------
    LaneFormatError
        Naming ``source`` and what is wrong with the document.
    ValueError
        For an unknown ``benchmark``.

    Examples
    --------
    >>> doc = {"benchmark": "llamas", "runs": [{"method": "PolyLaneNet", "metrics": {"f1": 88.40}}]}
    >>> [(r.method, r.metrics["f1"]) for r in runs_from_document(doc)]
    [('PolyLaneNet', 88.4)]
    >>> runs_from_document({"benchmark": "llamas", "metrics": {"F1": 88.4}}, method="X", source="a.json")
    Traceback (most recent call last):
    ...
    lanebench.errors.LaneFormatError: a.json: unknown llamas metric(s) 'F1'; the columns are f1, precision, recall
    """
    if benchmark is not None and benchmark not in _table_names():
        raise ValueError(f"unknown benchmark {benchmark!r}; choose one of {', '.join(_table_names())}")
    if not isinstance(doc, Mapping):
        raise LaneFormatError(source, None, f"expected a JSON object, got {type(doc).__name__}")
    declared = doc.get("benchmark")
    if declared is not None and declared not in _table_names():
        raise LaneFormatError(source, None, f"unknown benchmark {declared!r}; choose one of "
                              f"{', '.join(_table_names())}")
    if declared is not None and benchmark is not None and declared != benchmark:
        raise LaneFormatError(source, None, f"holds {declared} results, not {benchmark}")
    bench = declared or benchmark
    if bench is None:
        raise LaneFormatError(source, None, "the file does not say which benchmark it holds: add \"benchmark\" "
                              "or pass --benchmark")
    items, defaults = [doc], {}
    if "runs" in doc:
        items = doc["runs"]
        if not isinstance(items, list) or not items:
            raise LaneFormatError(source, None, "'runs' must be a non-empty list of runs")
        if method is not None and len(items) > 1:
            raise LaneFormatError(source, None, f"holds {len(items)} runs with their own method names; NAME= "
                                  "cannot be given for it")
        defaults = {k: doc[k] for k in ("method", "seed", "ours") if k in doc}
    out = []
    for i, item in enumerate(items):
        where = f"run {i + 1}: " if len(items) > 1 else ""
        if not isinstance(item, Mapping):
            raise LaneFormatError(source, None, f"{where}not a JSON object")
        if item.get("benchmark", bench) != bench:
            raise LaneFormatError(source, None, f"{where}holds {item['benchmark']} results in a {bench} file")
        try:
            r = _one_run(item, bench, method=method, default_method=default_method, iou=iou, options=options,
                         defaults=defaults)
        except ValueError as exc:
            raise LaneFormatError(source, None, f"{where}{exc}") from None
        out.append(Run(r.method, r.benchmark, r.metrics, seed=r.seed, ours=r.ours, source=source))
    return out


# ---------------------------------------------------------------------------------------------------------------
# the table model
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Cell:
    """One value of the table: mean and sample std over ``n`` runs (``std`` None for one run, ``mean`` None when
    no run reported it), and whether it is the column's best."""

    mean: float | None
    std: float | None = None
    n: int = 0
    best: bool = False

    def text(self, decimals: int) -> str:
        """The value as printed (``-`` when missing), ``mean ± std`` for several runs.

        >>> Cell(96.49, 0.1234, 6).text(2), Cell(None).text(2), Cell(1360.0, None, 1).text(0)
        ('96.49 ± 0.12', '-', '1360')
        """
        if self.mean is None:
            return "-"
        value = _fixed(self.mean, decimals)
        return value if self.std is None else f"{value} ± {_fixed(self.std, decimals)}"


@dataclass(frozen=True)
class Row:
    """One method: its cells in column order, the number of runs, and whether it is marked as ours."""

    method: str
    cells: tuple[Cell, ...]
    runs: int = 1
    ours: bool = False
    seeds: tuple[int | str | None, ...] = ()


@dataclass(frozen=True)
class Table:
    """A benchmark's table: columns (:func:`layout`), rows in the order the methods first appear, a caption."""

    benchmark: str
    columns: tuple[Column, ...]
    rows: tuple[Row, ...]
    caption: str = ""
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def aggregated(self) -> bool:
        """Whether any row is a mean over several runs."""
        return any(r.runs > 1 for r in self.rows)


def _fixed(value: float, decimals: int) -> str:
    text = f"{value:.{decimals}f}"
    return text[1:] if text.startswith("-") and float(text) == 0 else text  # no "-0.00"


def _aggregate(values: Sequence[float]) -> tuple[float | None, float | None]:
    if not values:
        return None, None
    mean = math.fsum(values) / len(values)
    if len(values) == 1:
        return mean, None
    var = math.fsum((v - mean) ** 2 for v in values) / (len(values) - 1)
    return mean, math.sqrt(var)


def _mark_best(cells: list[list[Cell]], columns: Sequence[Column]) -> list[list[Cell]]:
    for j, col in enumerate(columns):
        shown = [(i, float(_fixed(row[j].mean, col.decimals))) for i, row in enumerate(cells)
                 if row[j].mean is not None]
        if len(shown) < 2:
            continue
        pick = max if col.better == "higher" else min
        best = pick(v for _, v in shown)
        for i, v in shown:
            if v == best:
                c = cells[i][j]
                cells[i][j] = Cell(c.mean, c.std, c.n, True)
    return cells


def build_table(runs: Iterable[Run], benchmark: str | None = None, *, caption: str | None = None,
                mark_best: bool = True) -> Table:
    """Aggregate runs into a table: one row per method (in order of first appearance), mean ± std over its runs.

    Parameters
    ----------
    runs:
        The runs, all of one benchmark.
    benchmark:
        Which layout; by default that of the runs.
    caption:
        Table caption (default ``"Results on the <Benchmark> benchmark"``).
    mark_best:
        Mark each column's best value.

    Raises
    ------
    ValueError
        For runs of another benchmark, two runs of a method with the same seed, or no runs at all.

    Examples
    --------
    >>> runs = [Run("LaneAF", "tusimple", {"accuracy": a}, seed=s) for s, a in enumerate([95.5, 95.7, 95.6])]
    >>> t = build_table(runs)
    >>> t.rows[0].runs, t.rows[0].cells[1].text(2)
    (3, '95.60 ± 0.10')
    """
    runs = list(runs)
    if not runs:
        raise ValueError("no results to tabulate")
    bench = benchmark or runs[0].benchmark
    if bench not in _table_names():
        raise ValueError(f"unknown benchmark {bench!r}; choose one of {', '.join(_table_names())}")
    groups: dict[str, list[Run]] = {}
    for r in runs:
        if r.benchmark != bench:
            raise ValueError(f"{r.source or r.method}: {r.benchmark} results cannot go into a {bench} table")
        group = groups.setdefault(r.method, [])
        if r.seed is not None:
            for other in group:
                if other.seed == r.seed:
                    raise ValueError(f"method {r.method!r} has two runs with seed {r.seed!r} "
                                     f"({other.source or '?'} and {r.source or '?'}): give each run its own seed")
        group.append(r)
    columns = layout(bench)
    cells = []
    for group in groups.values():
        row = []
        for col in columns:
            values = [r.metrics[col.key] for r in group if r.metrics.get(col.key) is not None]
            mean, std = _aggregate(values)  # type: ignore[arg-type]
            row.append(Cell(mean, std, len(values)))
        cells.append(row)
    if mark_best:
        cells = _mark_best(cells, columns)
    rows = tuple(Row(m, tuple(c), len(g), any(r.ours for r in g), tuple(r.seed for r in g))
                 for (m, g), c in zip(groups.items(), cells, strict=True))
    notes = ("mean ± sample standard deviation over the runs of each method",) if any(r.runs > 1 for r in rows) \
        else ()
    title = caption if caption is not None else f"Results on the {get_benchmark(bench).title} benchmark"
    return Table(bench, columns, rows, title, notes)


# ---------------------------------------------------------------------------------------------------------------
# renderers
# ---------------------------------------------------------------------------------------------------------------


def _grid(table: Table, bold: str) -> tuple[list[str], list[list[str]]]:
    """Header and body cells as text, with ``bold`` (a format string with ``{}``) applied to best cells."""
    head = ["Method"] + (["Runs"] if table.aggregated else []) + [c.header for c in table.columns]
    body = []
    for row in table.rows:
        line = [bold.format(row.method) if row.ours else row.method]
        if table.aggregated:
            line.append(str(row.runs))
        for col, cell in zip(table.columns, row.cells, strict=True):
            text = cell.text(col.decimals)
            line.append(bold.format(text) if cell.best else text)
        body.append(line)
    return head, body


def _md_escape(text: str) -> str:
    return text.replace("|", "\\|")


def to_markdown(table: Table) -> str:
    """The table as GitHub Markdown, columns padded to equal width, best values in ``**bold**``.

    Notes (such as what ``±`` means) follow the table as a paragraph.
    """
    head, body = _grid(table, "**{}**")
    head = [_md_escape(h) for h in head]
    body = [[_md_escape(c) for c in line] for line in body]
    n_text = 1  # the method; numbers (the run count included) are right-aligned
    widths = [max(len(line[j]) for line in [head, *body]) for j in range(len(head))]
    widths = [max(w, 5) for w in widths]
    rule = [":" + "-" * (w - 1) if j < n_text else "-" * (w - 1) + ":" for j, w in enumerate(widths)]

    def fmt(cells: Sequence[str]) -> str:
        padded = (c.ljust(w) if j < n_text else c.rjust(w) for j, (c, w) in enumerate(zip(cells, widths, strict=True)))
        return "| " + " | ".join(padded) + " |"

    lines = [fmt(head), fmt(rule), *(fmt(line) for line in body)]
    if table.notes:
        lines += ["", *table.notes]
    return "\n".join(lines)


def _csv_number(value: float | None) -> str:
    return "" if value is None else format(value, ".12g")


def to_csv(table: Table) -> str:
    """The table as CSV: ``method``, ``runs``, one column per metric key (the mean at full precision), a
    ``<key>_std`` column after each when any row is aggregated, and ``best``: the keys of the columns this row
    is best in, separated by ``;``.

    >>> t = build_table([Run("A", "llamas", {"f1": 93.46}), Run("B", "llamas", {"f1": 96.07})])
    >>> print(to_csv(t))
    method,runs,f1,precision,recall,best
    A,1,93.46,,,
    B,1,96.07,,,f1
    <BLANKLINE>
    """
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    keys = []
    for c in table.columns:
        keys += [c.key, f"{c.key}_std"] if table.aggregated else [c.key]
    w.writerow(["method", "runs", *keys, "best"])
    for row in table.rows:
        vals = []
        for cell in row.cells:
            vals.append(_csv_number(cell.mean))
            if table.aggregated:
                vals.append(_csv_number(cell.std))
        best = ";".join(c.key for c, cell in zip(table.columns, row.cells, strict=True) if cell.best)
        w.writerow([row.method, row.runs, *vals, best])
    return buf.getvalue()


_LATEX_SPECIAL = {"&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{", "}": r"\}",
                  "~": r"\textasciitilde{}", "^": r"\textasciicircum{}", "\\": r"\textbackslash{}"}


def latex_escape(text: str) -> str:
    r"""Escape LaTeX's special characters.

    >>> print(latex_escape("F1 (%) & R_50"))
    F1 (\%) \& R\_50
    """
    return re.sub(r"[&%$#_{}~^\\]", lambda m: _LATEX_SPECIAL[m.group()], text)


def to_latex(table: Table, *, label: str | None = None) -> str:
    r"""The table as a LaTeX ``table`` with a booktabs ``tabular`` (``\usepackage{booktabs}``), best values in
    ``\textbf``, ``mean $\pm$ std`` for aggregated rows, rows marked as ours with their name in bold.

    ``label`` defaults to ``tab:<benchmark>``.
    """
    head, body = _grid(table, "\\textbf{{{}}}")
    spec = "@{}l" + "c" * (len(head) - 1) + "@{}"

    def esc(cell: str) -> str:
        if cell.startswith("\\textbf{") and cell.endswith("}"):
            return "\\textbf{" + esc(cell[len("\\textbf{"):-1]) + "}"
        return latex_escape(cell).replace(" ± ", " $\\pm$ ")

    lines = ["% made by lanebench table; needs \\usepackage{booktabs}", "\\begin{table}[t]", "\\centering",
             f"\\caption{{{latex_escape(table.caption)}}}", f"\\label{{{label or 'tab:' + table.benchmark}}}",
             f"\\begin{{tabular}}{{{spec}}}", "\\toprule", " & ".join(latex_escape(h) for h in head) + " \\\\",
             "\\midrule"]
    lines += [" & ".join(esc(c) for c in line) + " \\\\" for line in body]
    lines += ["\\bottomrule", "\\end{tabular}"]
    if table.notes:
        lines += ["\\par\\smallskip{\\footnotesize " + " ".join(latex_escape(n).replace("±", "$\\pm$")
                                                               for n in table.notes) + "}"]
    lines += ["\\end{table}"]
    return "\n".join(lines)


def render(table: Table, fmt: str, **options: Any) -> str:
    """:func:`to_markdown`, :func:`to_csv` or :func:`to_latex` by name (``markdown``, ``csv``, ``latex``)."""
    renderers = {"markdown": to_markdown, "csv": to_csv, "latex": to_latex}
    if fmt not in renderers:
        raise ValueError(f"unknown table format {fmt!r}; choose one of {', '.join(FORMATS)}")
    return renderers[fmt](table, **options)
