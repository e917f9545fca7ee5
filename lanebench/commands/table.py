"""``lanebench table``: paper-style tables (the layouts of :mod:`lanebench.benchmarks`) from results files.

Each positional argument is a results file, optionally prefixed with the method name: ``NAME=FILE``.  A file is
either what ``lanebench evaluate BENCHMARK --json FILE`` writes, or the simple schema of
:mod:`lanebench.app.tables` (numbers copied from a paper; one method or several).  Several files under one name are
several runs (seeds) of that method and are printed as mean ± std.  ``FILE`` may be a glob pattern, expanded
here (``laneaf='runs/seed*/culane.json'``), because the shell does not expand a pattern behind ``NAME=``.

The method name is, in this order: ``NAME=``, the file's ``method``, the file's name without ``.json``.  The seed
is the file's ``seed`` (runs without one are told apart by file).  MACs come from the file (``macs_g``) or from
``--macs NAME=GMACS``.
"""

from __future__ import annotations

import argparse
import sys

from lanebench.benchmarks import benchmark_names, specs

_SUFFIX_FORMATS = {".md": "markdown", ".markdown": "markdown", ".csv": "csv", ".tex": "latex"}
_GLOB = set("*?[")


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``table``."""
    p = sub.add_parser(
        "table",
        help="paper-style result tables (TuSimple, CULane, LLAMAS) as Markdown, CSV or LaTeX",
        description="Tabulate results files in the layout of the LaneAF paper's tables: TuSimple (F1, Acc, FP, "
        "FN, MACs), CULane (Total, the nine categories with Cross as an FP count, MACs), LLAMAS (F1, Precision, "
        "Recall). One row per method; several runs of a method (NAME=FILE given more than once, or a glob) are "
        "shown as mean ± std; the best value of each column is marked.",
        epilog="examples:\n"
        "  lanebench table dla34=runs/culane.json tests/data/paper_tables/laneaf_culane.json\n"
        "  lanebench table 'laneaf=runs/seed*/tusimple.json' --format latex --out table.tex\n"
        "  lanebench table a.json b.json --benchmark llamas --format csv",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("results", nargs="+", metavar="[NAME=]FILE",
                   help="a results file: 'lanebench evaluate ... --json' output or the simple paper-numbers "
                   "schema; NAME= names the method (repeat a NAME for several seeds); FILE may be a glob. A "
                   "simple-schema file of several methods ({\"runs\": [...]}) names its own methods: give it "
                   "without NAME=")
    p.add_argument("--benchmark", choices=benchmark_names("table"),
                   help="table layout (default: what the files say)")
    p.add_argument("--format", choices=("markdown", "csv", "latex"),
                   help="output format (default: from the --out suffix .md/.csv/.tex, else markdown)")
    p.add_argument("--out", metavar="FILE", help="write the table to FILE instead of printing it")
    p.add_argument("--iou", type=float, default=0.5,
                   help="benchmarks scored at IoU thresholds: which threshold of an evaluator file to show "
                   "(default 0.5)")
    for spec in specs("table"):  # options only one benchmark reads (its evaluator's table_metrics takes them)
        for opt in spec.table_options:
            p.add_argument(opt.flag, dest=opt.dest, choices=opt.choices, default=opt.default, help=opt.help)
    p.add_argument("--macs", action="append", default=[], metavar="NAME=GMACS",
                   help="MACs (in G) of a method, for files that do not hold them (repeatable)")
    p.add_argument("--ours", action="append", default=[], metavar="NAME",
                   help="print this method's name in bold, as papers mark their own rows (repeatable)")
    p.add_argument("--caption", help="caption (LaTeX; default 'Results on the <benchmark> benchmark')")
    p.add_argument("--label", help="LaTeX label (default tab:<benchmark>)")
    p.add_argument("--no-best", action="store_true", help="do not mark the best value of each column")
    p.add_argument("--allow-mixed", action="store_true",
                   help="tabulate evaluator files computed under different protocols (scorer, its version, lane "
                   "width, image size, list, ...: the fingerprint each 'lanebench evaluate --json' records); "
                   "without it they are refused, as their numbers do not compare")
    p.set_defaults(func=run)


def split_name(arg: str, exists=None) -> tuple[str | None, str]:
    """``NAME=FILE`` -> ``(NAME, FILE)``; ``FILE`` -> ``(None, FILE)`` (also when the whole argument is a file).

    >>> split_name("dla34=runs/a.json", exists=lambda p: False)
    ('dla34', 'runs/a.json')
    >>> split_name("runs/a.json"), split_name("=a.json", exists=lambda p: False)
    ((None, 'runs/a.json'), (None, '=a.json'))
    """
    import os

    exists = exists or os.path.exists
    name, sep, path = arg.partition("=")
    if not sep or not name or exists(arg):
        return None, arg
    return name, path


def expand(path: str) -> list[str]:
    """The files a ``FILE`` argument names: itself, or the sorted matches of a glob pattern (an error if none)."""
    import glob

    if not _GLOB & set(path):
        return [path]
    found = sorted(glob.glob(path))
    if not found:
        raise FileNotFoundError(f"no results file matches {path!r}")
    return found


def _read_json(path: str):
    from lanebench.textio import loads_json, read_text

    # bad bytes, malformed or too deeply nested JSON: one error line naming the file (never a RecursionError)
    return loads_json(read_text(path), path=path, line=None)


def _name_values(items: list[str], what: str) -> dict[str, float]:
    out = {}
    for item in items:
        name, sep, value = item.rpartition("=")
        try:
            out[name] = float(value)
        except ValueError:
            name = ""
        if not sep or not name:
            raise ValueError(f"{what} expects NAME=NUMBER, got {item!r}")
    return out


def table_options(args: argparse.Namespace) -> dict[str, str]:
    """The values of every benchmark's own ``lanebench table`` options (``BenchmarkSpec.table_options``)."""
    return {opt.dest: getattr(args, opt.dest) for spec in specs("table") for opt in spec.table_options}


def load_runs(args: argparse.Namespace, protocols: list | None = None) -> list:
    """Every run named on the command line, in order (reads the files; names and MACs applied).

    ``protocols``, when given, gets one ``(method, Protocol or None)`` per run: the protocol its file records
    (``lanebench evaluate --json``), None for a file without one (numbers copied from a paper)."""
    import os

    from lanebench.app.tables import Run, runs_from_document

    macs = _name_values(args.macs, "--macs")
    ours = set(args.ours)
    runs, seen = [], {}
    for arg in args.results:
        name, pattern = split_name(arg)
        for path in expand(pattern):
            key = os.path.realpath(path)
            if key in seen:
                raise ValueError(f"{path} is given twice ({seen[key]!r} and {arg!r}): each run counts once")
            seen[key] = arg
            stem = os.path.basename(path)
            stem = stem[: -len(".json")] if stem.endswith(".json") else stem
            doc = _read_json(path)
            found = runs_from_document(doc, benchmark=args.benchmark, method=name,
                                       default_method=stem, source=path, iou=args.iou, **table_options(args))
            recorded = _column_protocol(doc, args.iou)
            for r in found:
                if protocols is not None:
                    protocols.append((r.method, recorded))
                metrics = dict(r.metrics)
                if r.method in macs and metrics.get("macs_g") is None:
                    metrics["macs_g"] = macs[r.method]
                runs.append(Run(r.method, r.benchmark, metrics, seed=r.seed, ours=r.ours or r.method in ours,
                                source=r.source))
    unknown = sorted((set(macs) | ours) - {r.method for r in runs})
    if unknown:
        raise ValueError(f"--macs / --ours name no method of the table: {', '.join(unknown)}")
    return runs


def run(args: argparse.Namespace) -> int:
    """Print or write the table."""
    import os

    from lanebench.app.tables import build_table, render
    from lanebench.errors import LaneFormatError

    try:
        protocols: list = []
        runs = load_runs(args, protocols)
        benchmarks = sorted({r.benchmark for r in runs})
        if len(benchmarks) > 1:
            raise ValueError(f"the files hold results of several benchmarks ({', '.join(benchmarks)}): one table "
                             "per benchmark, so tabulate them separately")
        foot = protocol_foot(protocols, allow_mixed=args.allow_mixed)
        table = build_table(runs, caption=args.caption, mark_best=not args.no_best)
    except LaneFormatError:
        raise  # a bad results file: printed as FILE: reason by the CLI (exit 1)
    except ValueError as exc:
        print(f"lanebench table: error: {exc}", file=sys.stderr)
        return 2
    fmt = args.format or _SUFFIX_FORMATS.get(os.path.splitext(args.out or "")[1].lower(), "markdown")
    text = render(table, fmt, **({"label": args.label} if fmt == "latex" else {}))
    text = text if text.endswith("\n") else text + "\n"
    if foot and fmt == "csv":  # CSV stays data: how the numbers were computed goes to stderr
        print("\n".join(foot), file=sys.stderr)
    elif foot:  # how the numbers were computed, under the table (LaTeX: as comments)
        mark = "% " if fmt == "latex" else ""
        text += ("\n" if fmt == "markdown" else "") + "".join(f"{mark}{line}\n" for line in foot)
    if args.out:
        from lanebench.outputs import open_output  # atomic, never through a link

        with open_output(args.out, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
        print(f"wrote the {table.benchmark} table ({len(table.rows)} methods, {len(runs)} runs, {fmt}) to "
              f"{args.out}")
    else:
        sys.stdout.write(text)
    return 0


def _column_protocol(doc, iou: float):
    """The protocol a results document records, as one column of the table sees it (the one threshold shown), or
    None (a file without a record)."""
    from lanebench.protocol import Protocol

    record = doc.get("protocol") if isinstance(doc, dict) else None
    if not isinstance(record, dict):
        return None
    p = Protocol.from_dict(record)
    if p.iou_thresholds and any(abs(t - iou) < 1e-9 for t in p.iou_thresholds):
        p = p.replace(iou_thresholds=(iou,))  # a file scored at 0.5:0.95 shows its 0.5 column like a 0.5 file
    return p


def protocol_foot(protocols, *, allow_mixed: bool = False) -> list[str]:
    """The lines printed under a table: each protocol with its fingerprint and methods, and the methods whose files
    record none.  More than one recorded protocol is refused (ValueError) unless ``allow_mixed``.

    >>> from lanebench.protocol import Protocol
    >>> a = Protocol("culane", scorer_version="3", lane_width=30, lanebench_version="0.1.0")
    >>> protocol_foot([("A", a), ("B", a), ("SCNN", None)])[0].startswith("protocol " + a.fingerprint)
    True
    >>> protocol_foot([("A", a), ("B", a.replace(lane_width=15))])
    Traceback (most recent call last):
    ...
    ValueError: the results were computed under 2 protocols, so their numbers do not compare: ...
    """
    from lanebench.protocol import mixed_protocols

    groups = mixed_protocols(protocols)
    known = {fp: names for fp, names in groups.items() if fp != "unknown"}
    by_fp = {p.fingerprint: p for _, p in protocols if p is not None}
    lines = []
    for fp, names in known.items():
        lines.append(f"protocol {fp}: {by_fp[fp].describe()} (lanebench {by_fp[fp].lanebench_version}; "
                     f"{', '.join(dict.fromkeys(names))})")
    if "unknown" in groups and known:
        lines.append(f"no protocol recorded: {', '.join(dict.fromkeys(groups['unknown']))} (numbers from elsewhere)")
    if len(known) > 1 and not allow_mixed:
        raise ValueError(f"the results were computed under {len(known)} protocols, so their numbers do not compare: "
                         + "; ".join(lines[:len(known)]) + " (--allow-mixed tabulates them anyway)")
    return lines
