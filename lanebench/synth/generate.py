"""Generate a synthetic dataset in a benchmark's native layout: plan, draw, label, write."""

from __future__ import annotations

import os
import sys
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

from lanebench.synth.base import FrameSpec, Sample, frame_rng, split_counts
from lanebench.synth.render import render
from lanebench.synth.scene import sample_scene

__all__ = ["SynthSummary", "format_module", "generate", "iter_samples", "plan_frames"]


def format_module(dataset: str) -> ModuleType:
    """The synthetic-format module of ``dataset`` (its registry spec's ``synth``, :mod:`lanebench.benchmarks`).

    >>> format_module("culane").DATASET
    'culane'
    >>> format_module("kitti")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    ValueError: unknown benchmark 'kitti'; choose one of: tusimple, culane, llamas...
    """
    from lanebench.benchmarks import module_of

    return module_of(dataset, "synth")


@dataclass(frozen=True)
class SynthSummary:
    """What :func:`generate` wrote."""

    dataset: str
    root: str
    seed: int
    splits: Mapping[str, int]  #: frames per split
    categories: Mapping[str, int]  #: frames per scene style (CULane: the test categories)
    lanes: int  #: labelled lanes, all frames together
    files: int  #: files written (images, labels, masks, lists)
    test_categories: Mapping[str, int] = field(default_factory=dict)  #: CULane test frames per category

    @property
    def frames(self) -> int:
        """Frames written, all splits together."""
        return sum(self.splits.values())

    def format(self) -> str:
        """A few lines for people: what was written where."""
        splits = ", ".join(f"{k} {v}" for k, v in self.splits.items())
        styles = ", ".join(f"{k} {v}" for k, v in sorted(self.categories.items(), key=lambda kv: -kv[1]))
        lines = [
            f"wrote a synthetic {self.dataset} dataset to {self.root} (seed {self.seed})",
            f"  frames: {self.frames} ({splits}), labelled lanes: {self.lanes}, files: {self.files}",
            f"  scene styles: {styles}",
        ]
        if self.test_categories:
            cats = ", ".join(f"{k} {v}" for k, v in self.test_categories.items())
            lines.append(f"  test categories: {cats}")
        return "\n".join(lines)


def plan_frames(dataset: str, *, frames: int | None, seed: int = 0,
                splits: Sequence[str] | Mapping[str, int] | None = None) -> list[FrameSpec]:
    """The frames :func:`generate` would write, without drawing them (split, style, paths).

    >>> specs = plan_frames("culane", frames=20, seed=0)
    >>> [s.split for s in specs].count("test"), sorted({s.category for s in specs if s.split == "test"})[:3]
    (4, ['crowd', 'night', 'noline'])
    """
    fmt = format_module(dataset)
    counts = split_counts(frames, splits, fmt.SPLIT_WEIGHTS, fmt.SPLIT_ALIASES)
    return fmt.plan(counts, int(seed))


def _sample(fmt: ModuleType, spec: FrameSpec, seed: int) -> Sample:
    rng = frame_rng(seed, fmt.DATASET, spec.split, spec.index)
    scene = sample_scene(rng, fmt.PROFILE, spec.category, max_lines=spec.info.get("max_lines"))
    frame, native = fmt.label(scene, spec, rng)
    image = render(scene, rng)
    return Sample(spec, scene, image, frame, native)


def iter_samples(dataset: str, *, frames: int | None, seed: int = 0,
                 splits: Sequence[str] | Mapping[str, int] | None = None) -> Iterator[Sample]:
    """Draw the frames of a synthetic dataset in memory (nothing is written).

    Each :class:`~lanebench.synth.base.Sample` holds the image and the labels both as the converter's
    :class:`~lanebench.frame.Frame` and in native form.  Deterministic: a frame depends only on
    ``(seed, dataset, split, index in the split)``.
    """
    fmt = format_module(dataset)
    for spec in plan_frames(dataset, frames=frames, seed=seed, splits=splits):
        yield _sample(fmt, spec, int(seed))


def _check_out_dir(out: Path, overwrite: bool) -> None:
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"{out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise FileExistsError(f"{out} is not empty; choose an empty folder or pass overwrite=True")


def generate(dataset: str, out_dir: str | os.PathLike[str], *, frames: int | None, seed: int = 0,
             splits: Sequence[str] | Mapping[str, int] | None = None, jpeg_quality: int = 90,
             overwrite: bool = False, progress: bool | None = False) -> SynthSummary:
    """Write a synthetic dataset in the native layout of ``dataset`` under ``out_dir``.

    Parameters
    ----------
    dataset:
        A registered benchmark with a synthetic writer (``lanebench.benchmarks.benchmark_names("synth")``).
    out_dir:
        Dataset root to create; it must be empty or absent unless ``overwrite``.
    frames:
        Total number of frames, shared among ``splits`` (60 / 20 / 20 % for train / val / test by default).
    seed:
        Same seed, same arguments: byte-identical files.
    splits:
        Split names to write (``["train", "test"]``), or a mapping ``split -> frames`` (then ``frames`` may be
        ``None``).  LLAMAS calls its validation split ``valid``; ``val`` is accepted for it.
    jpeg_quality:
        JPEG quality of TuSimple and CULane images.
    overwrite:
        Write into a folder that is not empty (files of the same name are replaced, others are left alone).
    progress:
        Show a progress bar on stderr (``None``: only when stderr is a terminal).

    Returns
    -------
    SynthSummary
        Frames per split and style, labelled lanes, files written.
    """
    from tqdm import tqdm

    fmt = format_module(dataset)
    counts = split_counts(frames, splits, fmt.SPLIT_WEIGHTS, fmt.SPLIT_ALIASES)
    specs = fmt.plan(counts, int(seed))
    out = Path(out_dir)
    _check_out_dir(out, overwrite)
    out.mkdir(parents=True, exist_ok=True)
    writer = fmt.Writer(out, jpeg_quality=jpeg_quality, splits=tuple(counts))
    styles: Counter[str] = Counter()
    test_cats: Counter[str] = Counter()
    lanes = 0
    disable = None if progress is None else not progress
    for spec in tqdm(specs, desc=f"synth {dataset}", unit="frame", disable=disable, file=sys.stderr):
        sample = _sample(fmt, spec, int(seed))
        writer.add(sample)
        styles[spec.category] += 1
        if spec.split == getattr(fmt, "CATEGORY_SPLIT", None):
            test_cats[spec.category] += 1
        lanes += sum(len(lane) > 0 for lane in sample.frame.lanes)
    files = writer.close()
    test_categories = {c: test_cats[c] for c in fmt.PROFILE.category_weights} if test_cats else {}
    return SynthSummary(dataset, str(out), int(seed), dict(counts), dict(styles), lanes, files, test_categories)
