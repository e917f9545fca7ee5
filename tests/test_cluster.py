"""The cluster backends, run for real: cache builds and evaluation on a Dask LocalCluster and on a local Ray.

A cluster build must be byte-identical to the local joblib build of the same index, also when a worker is killed
in the middle of writing a shard; an address where nothing listens (or that never answers) must give one error
line naming the backend and the address, quickly.  One cluster of each kind serves the whole module (starting one
costs seconds).  In CI (``$CI`` set) a missing ``distributed`` or ``ray`` fails these tests instead of skipping
them: ``make test`` installs both.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from lanebench.frame import Frame
from lanebench.index import IndexHeader, write_index

N_FRAMES = 24
SHARD = 3  # -> 8 shards
KILL_SHARD = 2
# A small custom LaneAF geometry (the real sample function, on 64 x 128 images): output 8 x 16.
GEOMETRY = {"name": "tiny-64x128", "image_size": [64, 128], "crop_top": 0, "resize_to": None, "line_width": 4,
            "label_style": "order"}


def require(module: str):
    """Import ``module``; skip without it, but fail in CI, where the cluster tests must run."""
    try:
        return importlib.import_module(module)
    except ImportError:
        if os.environ.get("CI"):
            pytest.fail(f"{module} is not installed: CI must run the cluster tests ('make test' installs the dask "
                        "and ray extras)")
        pytest.skip(f"needs {module} (pip install 'lanebench[dask,ray]'; CI has it)")


def run_cli(*argv: str) -> int:
    from lanebench.cli import main

    return main(list(argv))


def tree_digest(root: Path) -> tuple[str, dict[str, str]]:
    """sha256 over every file under ``root`` (relative path and bytes, in sorted order), and each file's sha256."""
    files = {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
             for p in sorted(root.rglob("*")) if p.is_file() and p.name != ".lock"}
    whole = hashlib.sha256("".join(f"{k}\0{v}\n" for k, v in sorted(files.items())).encode()).hexdigest()
    return whole, files


def assert_same_cache(got: Path, want: Path) -> None:
    (a, fa), (b, fb) = tree_digest(got), tree_digest(want)
    assert sorted(fa) == sorted(fb), f"file sets differ: {sorted(set(fa) ^ set(fb))}"
    assert a == b, f"files differ: {[k for k in fa if fa[k] != fb[k]]}"
    assert not [k for k in fa if k.endswith(".tmp")], "a temporary file was left behind"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    """24 frames of 64 x 128 noise with 0-3 lanes each, and their index."""
    root = tmp_path_factory.mktemp("data")
    rng = np.random.default_rng(19)
    frames = []
    for i in range(N_FRAMES):
        rel = f"imgs/{i:03d}.png"
        (root / "imgs").mkdir(exist_ok=True)
        cv2.imwrite(str(root / rel), rng.integers(0, 256, (64, 128, 3), dtype=np.uint8))
        lanes = []
        for _ in range(int(rng.integers(0, 4))):
            ys = np.arange(63.0, 20.0, -6.0)
            lanes.append(np.stack([rng.uniform(10, 118) + rng.uniform(-1, 1) * (63 - ys), ys], axis=1))
        frames.append(Frame(rel, (64, 128), lanes))
    write_index(root / "index.jsonl", IndexHeader("synth", "train", "1", str(root)), frames)
    (root / "geometry.json").write_text(json.dumps(GEOMETRY))
    return root


def build_args(dataset: Path, out: Path, *extra: str) -> list[str]:
    return ["cache", "build", str(dataset / "index.jsonl"), "--geometry", str(dataset / "geometry.json"), "--out",
            str(out), "--shard-size", str(SHARD), "--no-progress", *extra]


@pytest.fixture(scope="module")
def local_cache(dataset, tmp_path_factory) -> Path:
    """The local joblib build (2 loky processes): what every cluster build must equal byte for byte."""
    out = tmp_path_factory.mktemp("local") / "cache"
    assert run_cli(*build_args(dataset, out, "--workers", "2")) == 0
    return out


@pytest.fixture(scope="module")
def kill_once(tmp_path_factory) -> Path:
    """The file whose presence arms the kill hook of lanebench.cache.shards (removed by the process it kills)."""
    return tmp_path_factory.mktemp("kill") / "armed"


def kill_env(kill_once: Path) -> dict[str, str]:
    """Environment of the cluster workers: the worker that writes shard KILL_SHARD while ``kill_once`` exists
    SIGKILLs itself halfway through the shard (one array renamed into place, the next in its temporary file)."""
    return {"LANEBENCH_CACHE_TEST_KILL_SHARD": str(KILL_SHARD), "LANEBENCH_CACHE_TEST_KILL_ONCE": str(kill_once)}


@pytest.fixture(scope="module")
def dask_cluster(kill_once):
    """A LocalCluster of 2 worker processes (1 thread each) and a client of it."""
    distributed = require("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                                       env=kill_env(kill_once))
    client = distributed.Client(cluster)
    client.wait_for_workers(2)
    yield cluster, client
    client.close()
    cluster.close()


@pytest.fixture(scope="module")
def ray_local(kill_once):
    """A local Ray of 2 CPUs, initialised in this process (lanebench uses it as it is and leaves it running)."""
    ray = require("ray")
    ray.init(num_cpus=2, include_dashboard=False, runtime_env={"env_vars": kill_env(kill_once)})
    yield ray
    ray.shutdown()


def free_port() -> int:
    """A local TCP port where nothing listens (bound, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --------------------------------------------------------------------------------------------------------------
# cache builds


def test_dask_cache_build_is_byte_identical_to_the_local_joblib_build(dataset, local_cache, dask_cluster, tmp_path):
    cluster, _ = dask_cluster
    out = tmp_path / "cache"
    assert run_cli(*build_args(dataset, out, "--backend", "dask", "--scheduler", cluster.scheduler_address)) == 0
    assert_same_cache(out, local_cache)
    assert run_cli("cache", "verify", str(out), "--no-progress") == 0


def test_dask_worker_killed_mid_shard_the_build_finishes_byte_identical(dataset, local_cache, dask_cluster,
                                                                        kill_once, tmp_path, capsys):
    cluster, client = dask_cluster
    before = set(client.run(os.getpid).values())
    out = tmp_path / "cache"
    kill_once.write_text("armed")
    assert run_cli(*build_args(dataset, out, "--backend", "dask", "--scheduler", cluster.scheduler_address)) == 0
    assert not kill_once.exists(), "no worker ran the kill hook"
    assert "built 8 shard(s)" in capsys.readouterr().out  # Dask ran shard 2 again on a live worker
    assert_same_cache(out, local_cache)  # the killed write's temporary file is gone, the shard complete
    client.wait_for_workers(2, timeout=60)  # the nanny restarts the killed worker
    after = set(client.run(os.getpid).values())
    assert len(before - after) == 1, "exactly one worker process was killed"


def test_ray_cache_build_is_byte_identical_to_the_local_joblib_build(dataset, local_cache, ray_local, tmp_path):
    out = tmp_path / "cache"
    assert run_cli(*build_args(dataset, out, "--backend", "ray")) == 0
    assert ray_local.is_initialized()  # lanebench used the Ray of this process and left it running
    assert_same_cache(out, local_cache)


def test_ray_worker_killed_mid_shard_the_build_resumes_byte_identical(dataset, local_cache, ray_local, kill_once,
                                                                      tmp_path, capsys):
    out = tmp_path / "cache"
    kill_once.write_text("armed")
    code = run_cli(*build_args(dataset, out, "--backend", "ray"))
    assert not kill_once.exists(), "no worker ran the kill hook"
    captured = capsys.readouterr()
    if code != 0:  # Ray's pool gives up on the task of the dead worker: one line, finished shards kept
        err = [line for line in captured.err.splitlines() if line.startswith("lanebench cache build: error")]
        assert err and "backend 'ray'" in err[0] and "run the same command again to resume" in err[0], captured.err
        assert run_cli(*build_args(dataset, out, "--backend", "ray")) == 0
    assert_same_cache(out, local_cache)


# --------------------------------------------------------------------------------------------------------------
# an address where nothing listens, or that never answers


def _cli(*argv: str, timeout: float = 60) -> tuple[subprocess.CompletedProcess, float]:
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", "import sys; from lanebench.cli import main; sys.exit(main())", *argv],
                          capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)
    return proc, time.monotonic() - t0


@pytest.mark.parametrize("backend, title", [("dask", "Dask scheduler"), ("ray", "Ray cluster")])
def test_scheduler_where_nothing_listens_is_one_line_within_10_s(dataset, tmp_path, backend, title):
    require("distributed" if backend == "dask" else "ray")
    address = f"127.0.0.1:{free_port()}"
    proc, seconds = _cli(*build_args(dataset, tmp_path / "cache", "--backend", backend, "--scheduler", address))
    assert proc.returncode == 1 and proc.stdout == ""
    assert proc.stderr.splitlines() == [f"lanebench cache build: error: backend '{backend}': cannot reach the {title} "
                                        f"at {address}: nothing listens there (connection refused)"]
    assert seconds < 10, f"{seconds:.1f} s"
    assert not (tmp_path / "cache" / "manifest.json").exists()


@pytest.mark.parametrize("backend", ["dask", "ray"])
def test_scheduler_that_never_answers_fails_after_the_connect_timeout(dataset, tmp_path, backend):
    require("distributed" if backend == "dask" else "ray")
    with socket.socket() as silent:  # accepts TCP connections (the kernel's backlog) and never says a word
        silent.bind(("127.0.0.1", 0))
        silent.listen(8)
        address = f"127.0.0.1:{silent.getsockname()[1]}"
        proc, seconds = _cli(*build_args(dataset, tmp_path / "cache", "--backend", backend, "--scheduler", address,
                                         "--connect-timeout", "1"))
    assert proc.returncode == 1
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and f"backend '{backend}'" in lines[0] and address in lines[0], proc.stderr
    assert "gave no answer within 1 s (--connect-timeout)" in lines[0]
    assert 1 <= seconds < 1 + 8, f"{seconds:.1f} s"  # the timeout, plus starting Python and importing the client


def test_connect_timeout_defaults_to_10_s_for_cache_build_and_evaluate():
    from lanebench.cli import build_parser
    from lanebench.parallel import DEFAULT_CONNECT_TIMEOUT

    parser = build_parser()
    build = parser.parse_args(["cache", "build", "i.jsonl", "--geometry", "g", "--out", "o"])
    evaluate = parser.parse_args(["evaluate", "culane", "--gt", "g", "--pred", "p"])
    assert build.connect_timeout == evaluate.connect_timeout == DEFAULT_CONNECT_TIMEOUT == 10.0
    assert evaluate.backend == "loky" and evaluate.scheduler is None


# --------------------------------------------------------------------------------------------------------------
# evaluation on a cluster


def test_chunks_run_on_the_dask_workers_in_item_order(dask_cluster):
    from distributed import get_task_stream

    from lanebench.parallel import chunks, map_chunks, run_chunked

    cluster, client = dask_cluster
    workers = set(client.scheduler_info()["workers"])
    items = list(range(50))
    # builtins only: the workers cannot import this test module, and Dask pickles the tasks by reference
    with get_task_stream(client) as stream, parallel_backend_dask(cluster) as n_jobs:
        sizes = map_chunks(len, items, 1)  # --workers 1: the cluster's 2 cores still get 4 chunks each
        same = run_chunked(list, items, 1)
    assert n_jobs == -1
    assert sizes == [b - a for a, b in chunks(50, 2)] and len(sizes) == 8
    assert same == items  # chunk results concatenated in item order
    ran_on = {task["worker"] for task in stream.data}
    assert len(stream.data) >= 2 and ran_on <= workers, (ran_on, workers)
    assert map_chunks(len, items, 1) == [50]  # outside the block: one chunk in this process again


def parallel_backend_dask(cluster):
    from lanebench.parallel import parallel_backend

    return parallel_backend("dask", scheduler=cluster.scheduler_address)


def write_culane(root: Path, n: int = 30, seed: int = 5) -> None:
    """A CULane-like folder: ground truth under root/gt (with list/test.txt), predictions under root/pred."""
    rng = np.random.default_rng(seed)
    entries = []
    for i in range(n):
        name = f"driver_0/{i:05d}"
        entries.append(f"/{name}.jpg")
        for kind, jitter in (("gt", 0.0), ("pred", 25.0)):
            folder = root / kind / "driver_0"
            folder.mkdir(parents=True, exist_ok=True)
            lines = []
            for x0 in rng.choice([300.0, 700.0, 1000.0, 1400.0], size=int(rng.integers(1, 5)), replace=False):
                ys = np.arange(580.0, 260.0, -20.0)
                xs = x0 + (820 - x0) * (580 - ys) / 400 + rng.normal(0, jitter)
                lines.append(" ".join(f"{x:.3f} {y:.0f}" for x, y in zip(xs, ys, strict=True)))
            (folder / f"{i:05d}.lines.txt").write_text("\n".join(lines) + "\n")
    (root / "gt" / "list").mkdir()
    (root / "gt" / "list" / "test.txt").write_text("\n".join(entries) + "\n")


def test_evaluate_culane_on_a_dask_cluster_gives_the_local_numbers(dask_cluster, tmp_path, capsys):
    distributed = require("distributed")
    cluster, client = dask_cluster
    write_culane(tmp_path)
    common = ["evaluate", "culane", "--gt", f"{tmp_path}/gt/", "--pred", f"{tmp_path}/pred/", "--iou", "0.3:0.7:0.2"]
    assert run_cli(*common, "--json", str(tmp_path / "local.json"), "--per-frame", str(tmp_path / "local.jsonl")) == 0
    local_out = capsys.readouterr().out
    with distributed.get_task_stream(client) as stream:
        assert run_cli(*common, "--backend", "dask", "--scheduler", cluster.scheduler_address, "--json",
                       str(tmp_path / "dask.json"), "--per-frame", str(tmp_path / "dask.jsonl")) == 0
    assert len(stream.data) >= 2, "the chunks did not run on the cluster"
    assert capsys.readouterr().out == local_out
    local, dask = (json.loads((tmp_path / f"{k}.json").read_text()) for k in ("local", "dask"))
    assert dask["metrics"] == local["metrics"] and dask["summary"] == local["summary"]
    counts = [local["metrics"]["groups"]["total"][t] for t in ("0.3", "0.5", "0.7")]
    assert all(c["tp"] > 0 and c["fp"] > 0 and c["fn"] > 0 for c in counts)  # numbers worth comparing
    assert (tmp_path / "dask.jsonl").read_text() == (tmp_path / "local.jsonl").read_text()


def test_evaluate_on_a_dask_scheduler_where_nothing_listens_is_one_line(tmp_path, capsys):
    require("distributed")
    write_culane(tmp_path, n=2)
    address = f"tcp://127.0.0.1:{free_port()}"
    t0 = time.monotonic()
    code = run_cli("evaluate", "culane", "--gt", f"{tmp_path}/gt/", "--pred", f"{tmp_path}/pred/", "--backend", "dask",
                   "--scheduler", address)
    assert code == 1 and time.monotonic() - t0 < 10
    assert capsys.readouterr().err.splitlines() == [
        f"lanebench evaluate culane: error: backend 'dask': cannot reach the Dask scheduler at {address}: nothing "
        "listens there (connection refused)"]


def test_evaluate_refuses_a_cluster_for_an_evaluator_without_workers(tmp_path, capsys):
    gt = tmp_path / "gt.json"
    gt.write_text("")
    code = run_cli("evaluate", "tusimple", "--gt", str(gt), "--pred", str(gt), "--backend", "dask")
    assert code == 1
    assert "--backend dask: the tusimple evaluator runs in one process" in capsys.readouterr().err


def test_evaluate_culane_on_ray_gives_the_local_numbers(ray_local, tmp_path, capsys):
    write_culane(tmp_path, n=12, seed=6)
    common = ["evaluate", "culane", "--gt", f"{tmp_path}/gt/", "--pred", f"{tmp_path}/pred/"]
    assert run_cli(*common, "--json", str(tmp_path / "local.json")) == 0
    local_out = capsys.readouterr().out
    assert run_cli(*common, "--backend", "ray", "--json", str(tmp_path / "ray.json")) == 0  # the Ray of this process
    assert capsys.readouterr().out == local_out
    local, ray = (json.loads((tmp_path / f"{k}.json").read_text()) for k in ("local", "ray"))
    assert ray["metrics"] == local["metrics"] and local["metrics"]["groups"]["total"]["0.5"]["tp"] > 0


def test_ray_with_a_progress_bar_runs_the_chunks(ray_local):
    """joblib's Ray backend cannot return a generator: with a bar showing (stderr a terminal), the chunked runner
    asks Ray for a list instead of failing with joblib's 'does not support return_as=generator'."""
    import io

    from lanebench.parallel import map_chunks, parallel_backend
    from lanebench.progress import progress_bar

    stream = io.StringIO()
    with progress_bar("score", enabled=True, stream=stream) as bar, parallel_backend("ray"):
        out = map_chunks(_sum_chunk, list(range(40)), 2)
    assert bar is not None and sum(out) == sum(range(40))


def _sum_chunk(xs: list[int]) -> int:
    return sum(xs)
