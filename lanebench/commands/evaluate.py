"""``lanebench evaluate BENCHMARK``: score predictions exactly as the benchmark's official tool does.

One sub-subcommand per registered benchmark with an evaluator (:mod:`lanebench.benchmarks`;
``lanebench evaluate tusimple ...``).  Only the chosen benchmark's evaluator module is imported, and only once its
arguments are parsed (or its ``--help`` is asked for), so ``lanebench --help`` and the other commands never pay
for it.  This command only parses, calls the evaluator's ``run_cli`` hook and prints: the hooks and the result
contract are in :mod:`lanebench.evaluation`.

Shared options
--------------
``--json FILE``: lanebench and evaluator version, benchmark, parameters, inputs with their sha256, metrics and
summary rows.  ``--csv FILE``: the summary rows.
``--markdown``: print the summary rows as a Markdown table instead of the readable table.  ``--per-frame FILE``:
one row per image as JSON Lines, or CSV when FILE ends in ``.csv``.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Iterable, Iterator, Mapping, Sequence
from typing import Any

from lanebench.benchmarks import specs
from lanebench.evaluation import describe_input as _describe_input  # noqa: F401 - the --json document and its
from lanebench.evaluation import evaluation_document, sha256_files, sha256_path  # noqa: F401 - helpers are library
from lanebench.evaluation import finite as _finite  # code (lanebench reproduce writes the same document)
from lanebench.outputs import open_output  # every output file: atomic, never through a link


class _BenchmarkParser(argparse.ArgumentParser):
    """The parser of one benchmark: its evaluator adds its arguments the first time the parser is used."""

    def __init__(self, *args: Any, benchmark: str, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._benchmark = benchmark
        self._populated = False

    def _populate(self) -> None:
        if self._populated:
            return
        self._populated = True
        from lanebench.benchmarks import module_of

        module_of(self._benchmark, "evaluator").add_arguments(self)
        _add_output_options(self)
        self.set_defaults(usage_error=self.error)  # run: a UsageError from the evaluator is reported as argparse does
        _add_parallel_options(self)

    def parse_known_args(self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None):
        self._populate()
        return super().parse_known_args(args, namespace)

    def format_help(self) -> str:
        self._populate()
        return super().format_help()

    def format_usage(self) -> str:
        self._populate()
        return super().format_usage()


def _add_output_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("output (shared by all benchmarks)")
    g.add_argument("--json", metavar="FILE", help="write all metrics, the evaluator version, the parameters and "
                   "the sha256 of every input to FILE")
    g.add_argument("--csv", metavar="FILE", help="write the summary table to FILE as CSV")
    g.add_argument("--markdown", action="store_true", help="print the summary table as Markdown instead of the "
                   "readable table")
    g.add_argument("--per-frame", metavar="FILE", help="write one row per image (scores and matches, for error "
                   "analysis) to FILE: JSON Lines, or CSV if FILE ends in .csv")
    g.add_argument("--strict", action="store_true", help="a missing prediction file is an error (exit 1) instead "
                   "of an image without lanes, as the official tool counts it (CULane, CurveLanes; TuSimple and "
                   "LLAMAS refuse missing predictions anyway)")
    g.add_argument("--no-progress", action="store_true", help="no progress bar (one is shown on stderr when it is "
                   "a terminal)")


_BACKENDS = ("loky", "dask", "ray")  # lanebench.parallel.BACKENDS less threading (the scorers hold the GIL)


def _add_parallel_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("parallel (shared by all benchmarks whose evaluator has --workers)")
    g.add_argument("--backend", choices=_BACKENDS, default="loky", help="where the per-image work runs: local "
                   "processes (loky, default: --workers of them), a Dask or a Ray cluster (the chunks of every "
                   "cluster core; the same numbers); the workers read the files at the same paths")
    g.add_argument("--scheduler", metavar="ADDR", help="dask/ray: the scheduler's address (default: "
                   "$DASK_SCHEDULER_ADDRESS / $RAY_ADDRESS; without one a local cluster of all cores is started)")
    g.add_argument("--connect-timeout", type=_positive_float, default=10.0, metavar="SECONDS", help="dask/ray: give "
                   "up on a --scheduler that does not answer after this long (default 10; where nothing listens, "
                   "at once)")


def _positive_float(text: str) -> float:
    from lanebench.commands._args import positive_float

    return positive_float(text)


@contextlib.contextmanager
def _parallel(args: argparse.Namespace) -> Iterator[None]:
    """Run the evaluator inside :func:`lanebench.parallel.parallel_backend` of ``--backend`` (a cluster only:
    ``loky`` is what the evaluators do with ``--workers`` anyway)."""
    backend = getattr(args, "backend", "loky")
    if backend == "loky":
        yield
        return
    if not hasattr(args, "workers"):
        raise ValueError(f"--backend {backend}: the {args.benchmark} evaluator runs in one process (it has no "
                         "--workers), there is nothing to send to a cluster")
    from lanebench.parallel import parallel_backend

    with parallel_backend(backend, scheduler=args.scheduler, connect_timeout=args.connect_timeout):
        yield


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``evaluate`` and one sub-subcommand per registered evaluator."""
    p = sub.add_parser(
        "evaluate",
        help="score predictions exactly as the official TuSimple / CULane / LLAMAS tools do",
        description="Score predictions against the ground truth with a faithful reimplementation of the "
        "benchmark's official evaluator: same numbers, same quirks, much faster. "
        "'lanebench evaluate BENCHMARK --help' lists the benchmark's options.",
    )
    bench = p.add_subparsers(dest="benchmark", metavar="BENCHMARK", parser_class=_BenchmarkParser)
    bench.required = True
    for spec in specs("evaluator"):
        bench.add_parser(spec.name, benchmark=spec.name, help=f"score {spec.title} predictions as the official tool "
                         "does", description=f"Score {spec.title} predictions exactly as the official {spec.title} "
                         "evaluator does.")
    p.set_defaults(func=run)


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}" if value == value else "nan"
    return "" if value is None else str(value)


def markdown_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """Rows of scalars as a Markdown table (columns in order of first appearance).

    >>> print(markdown_table([{"split": "total", "F1": 0.75}]))
    | split | F1 |
    |---|---|
    | total | 0.75 |
    """
    cols = list(dict.fromkeys(k for row in rows for k in row))
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(_cell(row.get(c)) for c in cols) + " |" for row in rows]
    return "\n".join(lines)


def _write_csv(path: str, rows: Iterable[Mapping[str, Any]]) -> None:
    import csv
    import json

    rows = [{k: (json.dumps(_finite(v)) if isinstance(v, (list, tuple, dict)) else v) for k, v in r.items()}
            for r in rows]
    cols = list(dict.fromkeys(k for row in rows for k in row))
    with open_output(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)


def run(args: argparse.Namespace) -> int:
    """Evaluate, print the table and write the requested files."""
    import json

    from lanebench.benchmarks import module_of
    from lanebench.evaluation import Evaluation, UsageError

    module = module_of(args.benchmark, "evaluator")
    from lanebench.options import check_shared_options

    try:  # one validation of --iou, --workers, --width, --size, ... whatever the benchmark (issue 11.5, 11.12)
        check_shared_options(args)
    except ValueError as exc:
        report = getattr(args, "usage_error", None)
        if report is None:
            raise
        report(str(exc))  # argparse: the usage line and the message on stderr, exit status 2
    from lanebench.parallel import BackendError
    from lanebench.progress import progress_bar, wanted

    try:
        # --backend dask|ray: the evaluator's run_chunked work goes to the cluster; the bar ticks off its chunks
        with _parallel(args), progress_bar(f"evaluate {args.benchmark}", enabled=wanted(args.no_progress)):
            ev: Evaluation = module.run_cli(args)
    except BackendError as exc:
        print(f"lanebench evaluate {args.benchmark}: error: {exc}", file=sys.stderr)
        return 1
    except UsageError as exc:
        report = getattr(args, "usage_error", None)
        if report is None:
            raise
        report(str(exc))  # argparse: the usage line and the message on stderr, exit status 2
    for warning in ev.warnings:
        print(warning, file=sys.stderr)
    missing = ev.missing_predictions or int(getattr(ev.result, "missing_predictions", 0) or 0)
    if args.strict and missing:
        from lanebench.errors import LaneFormatError

        raise LaneFormatError(str(getattr(args, "pred", "")), None, f"{missing} prediction file"
                              f"{' was' if missing == 1 else 's were'} not found (--strict: a missing prediction "
                              "is an error, not an image without lanes)")
    if ev.exit_message is not None:
        # the official tool's failure, as it ends: its output on stdout, sys.exit(message)
        if ev.stdout is not None:
            print(ev.stdout, flush=True)
        raise SystemExit(ev.exit_message)
    result = ev.result
    if ev.stdout is not None:
        print(ev.stdout)
    elif args.markdown:
        print(markdown_table(result.summary_rows()))
    else:
        print(result.format())
    if args.json:
        doc = evaluation_document(args.benchmark, module, ev)
        with open_output(args.json, "w", encoding="utf-8") as fh:
            json.dump(_finite(doc), fh, indent=1, allow_nan=False)
            fh.write("\n")
    if args.csv:
        _write_csv(args.csv, result.summary_rows())
    if args.per_frame:
        if args.per_frame.lower().endswith(".csv"):
            _write_csv(args.per_frame, result.per_frame_rows())
        else:
            with open_output(args.per_frame, "w", encoding="utf-8") as fh:
                for row in result.per_frame_rows():
                    fh.write(json.dumps(_finite(row), allow_nan=False) + "\n")
    return 0
