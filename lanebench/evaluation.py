"""The evaluator contract: what an evaluator module provides and what its result offers.

This module is evaluator-neutral library code (standard library only): the evaluators import
:class:`Evaluation` from here, and the CLI (``lanebench evaluate``) only parses arguments, calls the hooks and
prints.  ``docs/architecture.md`` ("Adding a benchmark, step by step") walks through a new evaluator.

The module-level hooks of an evaluator module (``spec.evaluator`` of :mod:`lanebench.benchmarks`)
-----------------------------------------------------------------------------------------------------
``VERSION: str``
    Bumped whenever a number it reports could change; written to ``--json``.
``evaluate(gt_frames, pred_frames, *, iou_thresholds=..., **params) -> Result``
    Pure: frames in, :class:`Result` out, frames matched by ``image_path``; no printing, no mutation of inputs.
    Benchmarks scored at IoU thresholds take them as ``iou_thresholds`` (a float or a sequence of floats); others
    (TuSimple) do not take that keyword.
``evaluate_files(gt, pred, **params) -> Result``
    The same over the native files, ground truth first, reading them as the official tool does.
``add_arguments(parser) -> None``
    The benchmark's own ``lanebench evaluate NAME`` options (``--gt``, ``--pred``, ``--iou``, ...).  The shared
    output options (``--json``, ``--csv``, ``--markdown``, ``--per-frame``) are added by the command.
``run_cli(args) -> Evaluation``
    Reads the inputs ``args`` names, evaluates and returns an :class:`Evaluation`.  It neither prints nor raises
    ``SystemExit``: bad input raises :class:`~lanebench.errors.LaneFormatError` or ``ValueError`` (one line on
    stderr, exit code 1); text the official tool would print goes in :attr:`Evaluation.stdout`.
``table_metrics(metrics, *, iou=0.5, **options) -> dict | None``
    The ``lanebench table`` numbers (keys of ``spec.table_columns``, in the units papers print) of a
    ``metrics()`` mapping as ``--json`` wrote it, or None when ``metrics`` is not this evaluator's shape.
    ``options`` holds the values of every benchmark's ``spec.table_options``; take yours, ignore the rest.
``validation_metrics(gt_frames, pred_frames, *, iou_thresholds=(0.5,)) -> dict[str, float]``
    A few plain floats (``f1`` first) for a training loop's validation log.
``result_metrics(result, *, iou_thresholds=(0.5,)) -> dict[str, float]``
    The same floats of a ``Result`` already computed: ``lanebench train`` scores its validation frames with
    :class:`lanebench.torch_metric.LaneMetric` (per-image results synced across ranks) and logs these.
``show_matches(args) -> (list[(FrameMatches, image_path)], description)``
    For ``lanebench show lanes``: each image's ground-truth and predicted lanes with which ones matched
    (:class:`lanebench.matches.FrameMatches`), read from ``args.gt`` / ``args.pred`` as ``run_cli`` does.

The :class:`Result` protocol
----------------------------
Every evaluator's result is a frozen dataclass with the methods of :class:`Result`.  ``to_frame()`` means the same
for every benchmark: the summary rows as a pandas DataFrame.  Per-image rows are ``per_frame_rows()`` (as a
DataFrame: :func:`per_frame_frame`); every benchmark's rows start with the same keys, :data:`PER_FRAME_KEYS`.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

if TYPE_CHECKING:  # pragma: no cover
    import pandas

__all__ = ["PER_FRAME_KEYS", "REQUIRED_HOOKS", "Evaluation", "EvaluatorModule", "Result", "UsageError",
           "describe_input", "evaluation_document", "finite", "per_frame_frame", "sha256_files", "sha256_path",
           "summary_frame"]


class UsageError(ValueError):
    """Options that do not go together (e.g. an option of another ``--metric``): ``lanebench evaluate`` reports it
    as argparse reports a usage error (the usage line, the message, exit status 2)."""


@runtime_checkable
class Result(Protocol):
    """What every evaluator's result provides (a frozen dataclass; see the module docstring)."""

    def metrics(self) -> dict[str, Any]:
        """Every metric by name, JSON-serialisable (nesting allowed; NaN and infinities become ``null``)."""
        ...

    def summary_rows(self) -> list[dict[str, Any]]:
        """The summary table as rows of scalars (``--csv``, ``--markdown``)."""
        ...

    def per_frame_rows(self) -> Iterable[dict[str, Any]]:
        """One JSON-serialisable row per image, starting with :data:`PER_FRAME_KEYS` (``--per-frame``)."""
        ...

    def to_frame(self) -> pandas.DataFrame:
        """:meth:`summary_rows` as a pandas DataFrame (pandas imported inside the method)."""
        ...

    def merge(self, other: Any) -> Any:
        """The result of both results' images together (per-image partial results add up)."""
        ...

    def format(self) -> str:
        """The readable table printed on stdout."""
        ...

    def official_text(self) -> str:
        """What the official tool prints for these numbers, as it prints it."""
        ...


@runtime_checkable
class EvaluatorModule(Protocol):
    """The module-level hooks of an evaluator module (a module satisfies this protocol structurally)."""

    VERSION: str

    def evaluate(self, gt_frames: Iterable[Any], pred_frames: Iterable[Any], **params: Any) -> Result: ...

    def evaluate_files(self, gt: Any, pred: Any, **params: Any) -> Result: ...

    def add_arguments(self, parser: argparse.ArgumentParser) -> None: ...

    def run_cli(self, args: argparse.Namespace) -> Evaluation: ...

    def table_metrics(self, metrics: Mapping[str, Any], *, iou: float = 0.5,
                      **options: Any) -> dict[str, float | None] | None: ...


#: The hooks every evaluator module must have (a test checks each registered evaluator).
REQUIRED_HOOKS: tuple[str, ...] = ("VERSION", "evaluate", "evaluate_files", "add_arguments", "run_cli",
                                   "table_metrics", "validation_metrics", "show_matches")


@dataclass(frozen=True)
class Evaluation:
    """What an evaluator's ``run_cli`` returns.

    Parameters
    ----------
    result:
        The evaluator's :class:`Result`.
    parameters:
        Every parameter that shaped the numbers (thresholds, limits, ...), JSON-serialisable.
    inputs:
        Inputs by role (``{"gt": ..., "pred": ...}``): a file, a folder (hashed over all its files: slow for a
        folder that also holds images), or a list of the files actually read (hashed in that order, cheap);
        written with their sha256 to ``--json``.
    stdout:
        Text to print instead of ``result.format()`` (e.g. the official tool's own output), or None.
    input_sha256:
        Digests the evaluator already has, by role; they replace hashing that role's input.
    warnings:
        Lines the command prints on stderr (e.g. files the official tool would silently count as empty).
    missing_predictions:
        Images whose prediction file was missing and that the official tool scores as images without lanes (CULane's
        C++); ``lanebench evaluate --strict`` makes any an error.  (Evaluators whose result has a
        ``missing_predictions`` count need not fill this.)
    exit_message:
        When not None, the run failed the way the official tool fails: the command prints :attr:`stdout` (if any),
        then exits with this message on stderr and status 1 (``sys.exit(message)``); ``result`` is then None.
    """

    result: Any
    parameters: Mapping[str, Any] = field(default_factory=dict)
    inputs: Mapping[str, str | Sequence[str]] = field(default_factory=dict)
    stdout: str | None = None
    input_sha256: Mapping[str, str] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    exit_message: str | None = None
    missing_predictions: int = 0


def summary_frame(result: Result) -> pandas.DataFrame:
    """``result.summary_rows()`` as a pandas DataFrame: what every ``Result.to_frame()`` returns."""
    import pandas

    return pandas.DataFrame(result.summary_rows())


#: The keys every benchmark's per-frame rows start with, in this order: the image, its ground-truth lanes and its
#: predicted lanes as the scorer counted them.  Benchmark-specific keys follow (per-threshold ``tp@T`` / ``fp@T`` /
#: ``fn@T`` where the scorer has IoU thresholds, TuSimple's per-frame ``acc`` / ``fp`` / ``fn`` rates, ...), and
#: ``matches`` (a list) where the scorer pairs lanes.
PER_FRAME_KEYS: tuple[str, ...] = ("image_path", "gt_lanes", "pred_lanes")


def per_frame_frame(result: Result) -> pandas.DataFrame:
    """``result.per_frame_rows()`` as a pandas DataFrame, one row per image (the same for every benchmark: the
    columns start with :data:`PER_FRAME_KEYS`); list-valued cells such as ``matches`` are kept as lists."""
    import pandas

    return pandas.DataFrame(list(result.per_frame_rows()))

# ---------------------------------------------------------------------------------------------------------------
# the --json document (``lanebench evaluate --json`` and ``lanebench reproduce`` write the same one)
# ---------------------------------------------------------------------------------------------------------------


def finite(value: Any) -> Any:
    """``value`` with NaN and infinities replaced by None, recursively (JSON has no NaN)."""
    if isinstance(value, float):
        return value if value == value and value not in (float("inf"), float("-inf")) else None
    if isinstance(value, Mapping):
        return {str(k): finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        return finite(value.item())
    return value


def _file_digest(path: str) -> str:
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def sha256_files(paths: Iterable[str], *, root: str | None = None) -> str:
    """One sha256 over several files: each file's name (relative to ``root`` if given) and content digest, in order.
    A missing file counts as the name with an empty digest (an evaluator may read "missing" as "no lanes")."""
    import hashlib
    import os

    h = hashlib.sha256()
    for p in paths:
        name = os.path.relpath(p, root).replace(os.sep, "/") if root else str(p)
        h.update(f"{name}\0{_file_digest(p) if os.path.isfile(p) else ''}\n".encode())
    return h.hexdigest()


def sha256_path(path: str) -> str:
    """sha256 of a file's bytes, or of a folder: its files' relative paths and contents, in sorted order."""
    import os

    if not os.path.isdir(path):
        return _file_digest(path)
    files = []
    for dirpath, dirnames, filenames in os.walk(path):
        dirnames.sort()
        files += [os.path.join(dirpath, name) for name in sorted(filenames)]
    return sha256_files(files, root=path)


def describe_input(role: str, value: str | Sequence[str], known: Mapping[str, str]) -> dict[str, Any]:
    """How ``--json`` records one input: its absolute path (or the number of files of a list) and its sha256
    (``known[role]`` when the evaluator already has it)."""
    import os

    if isinstance(value, (str, os.PathLike)):
        entry: dict[str, Any] = {"path": os.path.abspath(value)}
        entry["sha256"] = known[role] if role in known else sha256_path(str(value))
    else:
        files = [str(v) for v in value]
        entry = {"files": len(files), "sha256": known[role] if role in known else sha256_files(files)}
    return entry


def evaluation_document(benchmark: str, module: Any, evaluation: Evaluation) -> dict[str, Any]:
    """The ``lanebench evaluate --json`` document of an evaluation (NaN and infinities as None): versions,
    parameters, the protocol and its fingerprint (:func:`lanebench.protocol.evaluation_protocol`), the inputs with
    their sha256, the metrics, the summary rows and the warnings."""
    from lanebench import __version__
    from lanebench.protocol import evaluation_protocol

    ev, result = evaluation, evaluation.result
    version = getattr(module, "VERSION", None)
    return finite({
        "lanebench_version": __version__,
        "benchmark": benchmark,
        "evaluator": module.__name__,
        "evaluator_version": version,
        "parameters": dict(ev.parameters),
        # how the numbers were computed, and its fingerprint (lanebench reproduce compares the same record)
        "protocol": evaluation_protocol(benchmark, version, ev).to_dict(),
        "inputs": {role: describe_input(role, v, ev.input_sha256) for role, v in ev.inputs.items()},
        "metrics": result.metrics(),
        "summary": result.summary_rows(),
        "warnings": list(ev.warnings),  # what was printed on stderr (duplicated frames, ...), kept with the numbers
    })
