"""lanebench: lane-detection benchmarks made exact and fast.

Converters to one lane representation (:class:`lanebench.frame.Frame`), LaneAF training targets and caches,
faithful reimplementations of the official TuSimple / CULane / LLAMAS evaluators, and a LaneAF baseline.

Importing this package is cheap: it never imports torch (only :mod:`lanebench.baselines` does).
"""

from lanebench.errors import LaneFormatError
from lanebench.frame import Frame

__version__ = "0.1.0"
__all__ = ["Frame", "LaneFormatError", "__version__"]
