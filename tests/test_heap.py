"""lanebench.heap: the CLI keeps freed memory for reuse (glibc), so a fresh process stops refaulting its pages."""

from __future__ import annotations

import ctypes
import json
import os
import subprocess
import sys

import pytest

from lanebench import heap

try:
    ctypes.CDLL(None).gnu_get_libc_version  # noqa: B018
    GLIBC = True
except (OSError, AttributeError, TypeError):
    GLIBC = False

_CLEAN_ENV = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_") and k != "GLIBC_TUNABLES"}

# A fresh process: ten "frames" of the allocation pattern glibc's dynamic threshold handles badly (a decoded image,
# float buffers, a sample: freed together, more than twice the largest block), then the page faults per frame and
# the variables its children would inherit.
_FAULTS = """
import json, os, resource, sys
import numpy as np
from lanebench import heap
done = heap.keep_freed_memory() if sys.argv[1] == "keep" else None
def frame():
    a, b, c = np.ones(3 << 20, np.uint8), np.ones(2600 << 10, np.uint8), np.ones(1500 << 10, np.uint8)
    return int(a[-1]) + int(b[-1]) + int(c[-1])
frame()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(10):
    frame()
faults = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 10
print(json.dumps({"done": done, "faults": faults, "env": {k: v for k, v in os.environ.items() if "MALLOC" in k}}))
"""


def _run(mode: str, env: dict[str, str]) -> dict:
    out = subprocess.run([sys.executable, "-c", _FAULTS, mode], capture_output=True, text=True, check=True, env=env)
    return json.loads(out.stdout.splitlines()[-1])


@pytest.mark.skipif(not GLIBC, reason="the thresholds are glibc's (mallopt); other C libraries are left alone")
def test_kept_memory_is_set_here_and_for_the_workers():
    kept = _run("keep", _CLEAN_ENV)
    assert kept["done"] is True
    assert kept["env"] == {"MALLOC_MMAP_THRESHOLD_": str(heap.MMAP_THRESHOLD),
                           "MALLOC_TRIM_THRESHOLD_": str(heap.TRIM_THRESHOLD)}


@pytest.mark.skipif(not GLIBC, reason="the thresholds are glibc's (mallopt); other C libraries are left alone")
def test_kept_memory_removes_the_refaults_of_a_fresh_process():
    default = _run("default", _CLEAN_ENV)  # what the call removes (glibc 2.36, THP on madvise: ~1,760 per frame)
    assert default["env"] == {}
    if default["faults"] < 200:
        pytest.skip(f"this system does not refault the pattern ({default['faults']} page faults per frame; "
                    "e.g. transparent huge pages always on): nothing for the thresholds to remove")
    kept = _run("keep", _CLEAN_ENV)
    assert kept["faults"] < 50, (default, kept)


@pytest.mark.parametrize("variable", ["MALLOC_TRIM_THRESHOLD_", "MALLOC_ARENA_MAX", "GLIBC_TUNABLES"])
def test_a_malloc_setting_of_the_user_is_left_alone(variable):
    value = "glibc.malloc.trim_threshold=1000000" if variable == "GLIBC_TUNABLES" else "1000000"
    got = _run("keep", {**_CLEAN_ENV, variable: value})
    assert got["done"] is False
    assert got["env"] == ({} if variable == "GLIBC_TUNABLES" else {variable: value})


@pytest.mark.skipif(not GLIBC, reason="the thresholds are glibc's (mallopt); other C libraries are left alone")
def test_the_command_keeps_freed_memory():
    code = ("import os\nfrom lanebench import cli\ntry:\n    cli.main(['info', '--help'])\nexcept SystemExit:\n"
            "    pass\nprint(os.environ.get('MALLOC_MMAP_THRESHOLD_'), os.environ.get('MALLOC_TRIM_THRESHOLD_'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=_CLEAN_ENV)
    assert out.stdout.split()[-2:] == [str(heap.MMAP_THRESHOLD), str(heap.TRIM_THRESHOLD)]
