"""Synthetic lane datasets in each benchmark's native layout, for tests, demos and benchmarks (no downloads).

:func:`generate` draws road scenes (a pinhole camera over a flat road: perspective lanes meeting at a vanishing
point, curves, dashed and solid paint, 2 to 6 lane lines, vehicles that hide the paint, light and weather styles
named after the CULane test categories) and writes the images and labels exactly as TuSimple, CULane or LLAMAS
lay them out, so that the lanebench converters, the official-tool reimplementations and LaneAF's loaders read
them as they read the real data.  Everything is a function of the seed: the same call writes the same bytes.

Modules: :mod:`~lanebench.synth.scene` (geometry), :mod:`~lanebench.synth.render` (pixels),
:mod:`~lanebench.synth.tusimple` / :mod:`~lanebench.synth.culane` / :mod:`~lanebench.synth.llamas` (native
layouts), :mod:`~lanebench.synth.generate` (the driver).
"""

from lanebench.synth.base import FrameSpec, Sample
from lanebench.synth.generate import SynthSummary, generate, iter_samples, plan_frames

__all__ = ["FrameSpec", "Sample", "SynthSummary", "generate", "iter_samples", "plan_frames"]
