"""lanebench.jit's skip of numba's import-time BLAS probe (LANEBENCH_NUMBA_BLAS_PROBE=0, set by the CLI): numba
loads without scipy.linalg, leaves no trace in sys.modules, and np.dot still compiles and agrees with numpy.
Each case runs in a fresh interpreter: the probe happens once per process."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

pytest.importorskip("numba")

_CASE = r"""
import sys, threading
from lanebench.jit import kernels
if {thread}:
    t = threading.Thread(target=threading.Event().wait, daemon=True); t.start()
mod = kernels("lanebench.decimal_lines_jit")
assert mod is not None
import numba.np.arraymath  # (where kernels() did not import it: numba's own probe runs now)
linalg = "scipy.linalg" in sys.modules
assert sys.modules.get("scipy.linalg.cython_blas", 0) is not None  # no sentinel left behind
import numba, numpy as np
dot = numba.njit(lambda a, b: np.dot(a, b))
a = np.arange(12.0).reshape(3, 4); b = np.arange(8.0).reshape(4, 2)
assert np.array_equal(dot(a, b), a @ b)
import scipy.linalg  # imports as usual afterwards
print("probed" if linalg else "skipped")
"""


@pytest.mark.parametrize(("probe", "thread", "expected"), [
    ("0", False, "skipped"),  # the CLI's setting
    ("1", False, "probed"),  # numba's own behaviour
    ("0", True, "probed"),  # another thread could import meanwhile: left alone
])
def test_blas_probe_skip(probe: str, thread: bool, expected: str) -> None:
    env = {**os.environ, "LANEBENCH_NUMBA_BLAS_PROBE": probe}
    env.pop("LANEBENCH_JIT", None)
    run = subprocess.run([sys.executable, "-c", _CASE.format(thread=thread)], capture_output=True, text=True,
                         env=env, timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == [expected]


def test_the_cli_sets_the_skip() -> None:
    code = "import os, lanebench.cli; print(os.environ['LANEBENCH_NUMBA_BLAS_PROBE'])"
    env = {k: v for k, v in os.environ.items() if k != "LANEBENCH_NUMBA_BLAS_PROBE"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert out.stdout.strip() == "0"
