"""The CLI fuzz test (tests/test_fuzz_cli.py) in its long mode: many more examples, randomised, with a report.

Run: ``.venv/bin/python benchmarks/bench_fuzz_cli.py [--examples N] [--report FILE]``.

It runs ``pytest tests/test_fuzz_cli.py`` with ``LANEBENCH_FUZZ_EXAMPLES=N`` (default 3000) and
``LANEBENCH_FUZZ_REPORT=FILE``, then prints how many mutated inputs were tried and how each ended: a result (``ok``),
one error line naming the file (``error``), a usage error (``usage``) or ``cache verify``'s report of a damaged
cache (``damaged``), by scenario and mutation.  Any traceback, signal, runaway memory, leftover temporary file or
write outside the example's folder fails the run (exit status 1) with hypothesis's minimal failing example.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--examples", type=int, default=3000, help="hypothesis examples to run (default 3000)")
    ap.add_argument("--report", help="JSON report file (default: a temporary file)")
    args = ap.parse_args()
    report = Path(args.report or tempfile.mkstemp(suffix=".json", prefix="fuzz_cli_")[1])
    env = dict(os.environ, LANEBENCH_FUZZ_EXAMPLES=str(args.examples), LANEBENCH_FUZZ_REPORT=str(report))
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
                           str(REPO / "tests" / "test_fuzz_cli.py")], cwd=REPO, env=env)
    seconds = time.perf_counter() - t0
    try:
        data = json.loads(report.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        data = {"cases": 0}
    print(f"\nfuzz_cli: {data.get('cases', 0)} mutated inputs in {seconds:.0f} s, load {os.getloadavg()[0]:.1f}; "
          + ", ".join(f"{k} {data.get(k, 0)}" for k in ("ok", "error", "usage", "damaged"))
          + f"; {'PASSED' if proc.returncode == 0 else 'FAILED'}")
    by_scenario: Counter = Counter()
    for key, n in data.get("by_scenario_op_outcome", {}).items():
        scenario, _, outcome = key.split(" ")
        by_scenario[(scenario, outcome)] += n
    for (scenario, outcome), n in sorted(by_scenario.items()):
        print(f"  {scenario:<36} {outcome:<8} {n}")
    print(f"report: {report}")
    return proc.returncode


if __name__ == "__main__":
    sys.exit(main())
