"""The benchmark scripts' wiring (registries, the shared timing helper); the benchmarks themselves are not run."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

from lanebench.benchmarks import benchmark_names

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture
def benchmarks_path(monkeypatch):
    """Import the scripts as they import each other: their folder first on sys.path."""
    monkeypatch.syspath_prepend(str(BENCHMARKS))


def test_bench_converters_reports_registered_converters(benchmarks_path):
    """Every entry is a registered converter, and the three benchmarks' converters are there (the benchmarks and
    formats registered later have no entry yet)."""
    bench_converters = importlib.import_module("bench_converters")
    names = [name for name, _ in bench_converters.BENCHES]
    assert set(names) <= set(benchmark_names("converter"))
    assert {"tusimple", "culane", "llamas"} <= set(names)


@pytest.mark.parametrize("script", ["bench_converters", "bench_converter_culane", "bench_evaluator_culane",
                                    "bench_evaluators", "bench_llamas"])
def test_scripts_time_with_the_shared_helper(benchmarks_path, script):
    module = importlib.import_module(script)
    timing = importlib.import_module("_timing")
    assert not hasattr(module, "_best") and not hasattr(module, "_cpu")
    used = [name for name in ("best_of", "best_wall") if hasattr(module, name)]
    assert used and all(getattr(module, name) is getattr(timing, name) for name in used)


def test_best_of_runs_repeat_times_and_gives_wall_and_cpu_seconds(benchmarks_path):
    timing = importlib.import_module("_timing")
    calls: list[int] = []
    wall, cpu = timing.best_of(lambda: calls.append(sum(range(20_000))), 3)
    assert len(calls) == 3 and 0 < wall < 5 and 0 <= cpu < 5
    assert 0 < timing.best_wall(lambda: calls.append(0), 2) < 5 and len(calls) == 5
