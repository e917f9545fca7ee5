"""lanebench.scipy_compiled: scipy's compiled FITPACK and linear_sum_assignment modules without their packages'
__init__ (each case in a fresh interpreter: what is imported is per process)."""

from __future__ import annotations

import subprocess
import sys

_CASE = r"""
import sys
import numpy as np
import lanebench.evaluators.llamas_f1, lanebench.evaluators.culane_laneatt
heavy = sorted(m for m in ("scipy.optimize", "scipy.interpolate", "scipy.linalg", "scipy.sparse") if m in sys.modules)
assert heavy == [], heavy
from lanebench.evaluators import laneatt_metric as lm
from lanebench.scipy_compiled import linear_sum_assignment
rng = np.random.default_rng(0)
costs = [rng.random((m, n)) for m in range(1, 6) for n in range(1, 6)] + [np.ones((3, 3)), np.zeros((2, 4))]
mine = [linear_sum_assignment(c) for c in costs]
pts = np.cumsum(rng.normal(size=(12, 2)), axis=0)
fit = lm.interpolate_lane(pts)
import scipy.optimize, scipy.interpolate
from scipy.interpolate import splev, splprep
from scipy.interpolate._fitpack_impl import dfitpack_int
# the packages, imported after, use the modules already loaded (one copy of each)
assert lm._FITPACK is sys.modules["scipy.interpolate._fitpack"]
assert lm._DFITPACK is sys.modules["scipy.interpolate._dfitpack"]
assert scipy.optimize.linear_sum_assignment is sys.modules["scipy.optimize._lsap"].linear_sum_assignment
assert lm._DFITPACK_INT == dfitpack_int
for c, (r, k) in zip(costs, mine):
    r2, k2 = scipy.optimize.linear_sum_assignment(c)
    assert r.tolist() == r2.tolist() and k.tolist() == k2.tolist()
tck, _ = splprep([pts[:, 0], pts[:, 1]], s=0, t=50, k=3)
assert fit.tolist() == np.array(splev(np.linspace(0.0, 1.0, 50), tck)).T.tolist()
print("ok")
"""


def test_scorers_load_scipys_compiled_modules_without_the_packages():
    """The LLAMAS and LaneATT scorers import neither scipy.optimize nor scipy.interpolate (~0.45 s of CPU);
    the compiled modules they use are the ones the packages export once imported, with the same results."""
    run = subprocess.run([sys.executable, "-c", _CASE], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["ok"]
