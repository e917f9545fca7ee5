"""Run a function over contiguous chunks of a list, in this process or on joblib workers; results in item order.

Standard library only at import time (joblib is imported when more than one worker gets work).  The evaluators
use it for their per-image work: the chunking never changes a result, only how the work is split.

:func:`parallel_backend` picks where joblib's workers are: local processes (``loky``, the default), threads, a
Dask cluster (``dask``) or a Ray cluster (``ray``).  Inside it, :func:`map_chunks` sends its chunks to that
cluster, as many chunks as for a local run with one worker per cluster core; the cache builder runs its shard
tasks inside it too.  Reaching a cluster is bounded by a connect timeout (:data:`DEFAULT_CONNECT_TIMEOUT`):
an address where nothing listens fails at once, one that does not answer after the timeout, both as a
:class:`BackendError` naming the backend and the address.
"""

from __future__ import annotations

import contextlib
import contextvars
import logging
import os
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TypeVar

__all__ = ["BACKENDS", "CLUSTER_BACKENDS", "DEFAULT_CONNECT_TIMEOUT", "BackendError", "chunks", "map_chunks",
           "parallel_backend", "run_chunked"]

R = TypeVar("R")

#: joblib backends lanebench runs on: local processes, local threads, a Dask cluster, a Ray cluster.
BACKENDS: tuple[str, ...] = ("loky", "threading", "dask", "ray")
#: the backends whose workers may run on other machines.
CLUSTER_BACKENDS: tuple[str, ...] = ("dask", "ray")
#: seconds to reach a cluster's scheduler before giving up (``--connect-timeout``).
DEFAULT_CONNECT_TIMEOUT = 10.0

_DEFAULT_PORTS = {"dask": 8786, "ray": 6379}
_TITLES = {"dask": "Dask scheduler", "ray": "Ray cluster"}

# The cores of the cluster that the innermost parallel_backend() reached (None: no cluster).  A context variable,
# as joblib's own parallel_config, so that it holds only inside the ``with`` block of this thread.
_CLUSTER_CORES: contextvars.ContextVar[int | None] = contextvars.ContextVar("lanebench_cluster_cores", default=None)


class BackendError(RuntimeError):
    """A parallel backend that cannot be used: its package is not installed or its cluster cannot be reached."""


def chunks(n: int, workers: int) -> list[tuple[int, int]]:
    """Contiguous non-empty ``(start, stop)`` spans covering ``range(n)``: one for one worker, else up to four per
    worker (so a slow chunk does not hold the others up), of near-equal sizes.

    The bounds are ``numpy.linspace(0, n, k + 1).round()`` (round half to even), computed without numpy.

    >>> chunks(10, 1)
    [(0, 10)]
    >>> chunks(10, 2)
    [(0, 1), (1, 2), (2, 4), (4, 5), (5, 6), (6, 8), (8, 9), (9, 10)]
    >>> chunks(3, 4)
    [(0, 1), (1, 2), (2, 3)]
    >>> chunks(0, 4)
    []
    """
    if n <= 0:
        return []
    k = max(1, min(n, workers * 4 if workers > 1 else 1))
    step = n / k  # numpy.linspace: start + i * step, the last bound exactly ``n``
    bounds = [round(i * step) for i in range(k)] + [n]
    return [(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a]


def map_chunks(fn: Callable[..., R], items: Sequence[Any], workers: int, *args: Any) -> list[R]:
    """``[fn(chunk, *args) for chunk in chunks of items]``, in chunk order: in this process for one worker (or a
    single chunk), else on ``workers`` joblib processes.  Inside :func:`parallel_backend` with a cluster, the
    chunks are those of ``max(workers, cluster cores)`` workers and run on the cluster.

    Raises ``ValueError`` when ``workers < 1``.

    >>> map_chunks(sum, [1, 2, 3, 4], 1)
    [10]
    """
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    cluster = _CLUSTER_CORES.get()
    if cluster is not None:  # inside parallel_backend("dask" | "ray"): chunks for every core of the cluster
        workers = max(workers, cluster)
    return _run_spans(fn, items, chunks(len(items), workers), workers, cluster, args)


def _run_spans(fn: Callable[..., R], items: Sequence[Any], spans: list[tuple[int, int]], workers: int,
               cluster: int | None, args: tuple[Any, ...]) -> list[R]:
    """``fn`` over the spans, in span order; ticks a :mod:`lanebench.progress` bar off as chunks finish."""
    from lanebench.progress import current

    bar = current()
    if bar is not None:
        bar.add(len(items))
    if workers == 1 or len(spans) <= 1:
        out = []
        for a, b in spans:
            out.append(fn(items[a:b], *args))
            if bar is not None:
                bar.advance(b - a)
        return out
    from joblib import Parallel, delayed

    # on a cluster the backend takes every core it has (a Ray pool of more actors than cores would wait forever)
    from joblib.parallel import get_active_backend

    # a generator lets the bar move per chunk; joblib's Ray backend cannot return one (ValueError "does not support
    # return_as=generator"), so there the bar moves once, when every chunk is back
    streams = bar is not None and getattr(get_active_backend()[0], "supports_return_generator", False)
    parallel = Parallel(n_jobs=-1 if cluster is not None else workers, return_as="generator" if streams else "list")
    results = []
    for (a, b), r in zip(spans, parallel(delayed(fn)(items[a:b], *args) for a, b in spans), strict=True):
        results.append(r)
        if bar is not None:
            bar.advance(b - a)
    return results


def run_chunked(fn: Callable[..., Sequence[Any]], items: Sequence[Any], workers: int, *args: Any) -> list[Any]:
    """``fn(chunk, *args)`` over chunks of ``items`` (see :func:`map_chunks`), each returning one result per item;
    the results concatenated in item order.

    >>> run_chunked(lambda xs, k: [x * k for x in xs], [1, 2, 3], 1, 10)
    [10, 20, 30]
    """
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    from lanebench.progress import current

    cluster = _CLUSTER_CORES.get()
    if cluster is not None:
        workers = max(workers, cluster)
    spans = chunks(len(items), workers)
    if current() is not None and (workers == 1 or len(spans) <= 1):
        spans = chunks(len(items), 25)  # a bar to watch: up to 100 chunks in this process, the same results
    return [r for part in _run_spans(fn, items, spans, workers, cluster, args) for r in part]


# --------------------------------------------------------------------------------------------------------------
# backends


def _tcp_host_port(address: str, default_port: int) -> tuple[str, int] | None:
    """``(host, port)`` of a TCP address (``tcp://h:p``, ``tls://h:p``, ``ray://h:p``, ``h:p``, ``[v6]:p``, ``h``);
    None for an address that is not host and port (``inproc://...``, ``ucx://...``, ``auto``, ``local``).

    >>> _tcp_host_port("tcp://10.0.0.5:8786", 8786), _tcp_host_port("[::1]:6379", 1), _tcp_host_port("node7", 6379)
    (('10.0.0.5', 8786), ('::1', 6379), ('node7', 6379))
    >>> _tcp_host_port("inproc://x/1/2", 8786) is None, _tcp_host_port("auto", 6379) is None
    (True, True)
    """
    scheme, sep, rest = address.partition("://")
    if not sep:
        scheme, rest = "tcp", address
    if scheme not in ("tcp", "tls", "ray", "ws", "wss") or rest in ("", "auto", "local"):
        return None
    rest = rest.split("/", 1)[0]
    if rest.startswith("["):  # [IPv6]:port
        host, _, tail = rest[1:].partition("]")
        port_text = tail[1:] if tail.startswith(":") else ""
    elif rest.count(":") == 1:
        host, port_text = rest.split(":")
    else:
        host, port_text = rest, ""
    if not host:
        return None
    try:
        port = int(port_text) if port_text else default_port
    except ValueError:
        return None
    return host, port


def _probe(backend: str, address: str, timeout: float) -> None:
    """One TCP connection to ``address``: nothing listening fails at once, no answer after ``timeout`` seconds.

    The clients' own retries would hide both: a Dask client retries a refused connection until its timeout, and
    ``ray.init`` retries for minutes.
    """
    import socket

    hostport = _tcp_host_port(address, _DEFAULT_PORTS[backend])
    if hostport is None:
        return
    where = f"backend {backend!r}: cannot reach the {_TITLES[backend]} at {address}"
    try:
        with socket.create_connection(hostport, timeout=timeout):
            pass
    except ConnectionRefusedError:
        raise BackendError(f"{where}: nothing listens there (connection refused)") from None
    except TimeoutError:
        raise BackendError(f"{where}: no answer within {timeout:g} s (--connect-timeout)") from None
    except OSError as exc:
        raise BackendError(f"{where}: {exc.strerror or exc}") from None


def _within(timeout: float, fail: str, connect: Callable[[], R]) -> R:
    """``connect()``, or :class:`BackendError` ``fail`` when it has not returned after ``timeout`` seconds.

    Neither client bounds its handshake: a ``distributed.Client`` waits forever on a peer that accepts the TCP
    connection and never answers (its ``timeout`` covers the connection only), and ``ray.init`` retries for
    minutes.  So ``connect`` runs in a daemon thread that is abandoned after the timeout (neither call can be
    cancelled; the process is about to report the error and exit).
    """
    import threading

    box: dict[str, Any] = {}

    def run() -> None:
        try:
            box["value"] = connect()
        except BaseException as exc:  # handed to the caller's thread below
            box["error"] = exc

    thread = threading.Thread(target=run, name="lanebench-connect", daemon=True)
    thread.start()
    thread.join(timeout)
    if thread.is_alive():
        raise BackendError(fail)
    if "error" in box:
        raise box["error"]
    return box["value"]


@contextlib.contextmanager
def parallel_backend(backend: str = "loky", *, workers: int | None = None, scheduler: str | None = None,
                     connect_timeout: float = DEFAULT_CONNECT_TIMEOUT) -> Iterator[int]:
    """Run joblib's work (and :func:`map_chunks`) on ``backend`` inside the ``with`` block; yield the ``n_jobs``
    to give :class:`joblib.Parallel` (``-1`` on a cluster: all of its cores).

    ``loky`` and ``threading`` run ``workers`` (default 1) local processes or threads.  ``dask`` connects to the
    scheduler at ``scheduler`` (default ``$DASK_SCHEDULER_ADDRESS``; without one, a client already made in this
    process, else a local cluster of ``workers`` processes, default all cores); ``ray`` likewise (``$RAY_ADDRESS``,
    a Ray already initialised in this process, else a local Ray of ``workers`` CPUs).  A cluster this function
    connected to or started is closed again at the end of the block.

    Raises :class:`BackendError` when the backend's package is missing or its cluster cannot be reached within
    ``connect_timeout`` seconds (the message names the backend and the address), ``ValueError`` for an unknown
    backend or a timeout that is not positive.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    if not connect_timeout > 0:
        raise ValueError(f"the connect timeout must be a positive number of seconds, got {connect_timeout}")
    import joblib

    if backend in ("loky", "threading"):
        n = workers or 1
        with joblib.parallel_config(backend=backend, n_jobs=n):
            yield n
        return
    connect = _dask_client if backend == "dask" else _ray_cluster
    with connect(workers, scheduler, float(connect_timeout)) as cores, joblib.parallel_config(backend=backend,
                                                                                              n_jobs=-1):
        token = _CLUSTER_CORES.set(max(1, cores))
        try:
            yield -1
        finally:
            _CLUSTER_CORES.reset(token)


@contextlib.contextmanager
def _dask_client(workers: int | None, scheduler: str | None, timeout: float) -> Iterator[int]:
    """A ``distributed.Client`` (the default client while it lasts); yields the cluster's worker threads."""
    try:
        import distributed
    except ImportError as exc:
        raise BackendError("backend 'dask' needs the 'dask' and 'distributed' packages "
                           "(pip install 'lanebench[dask]', or pip install 'dask[distributed]')") from exc
    address = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS")
    if address is None:
        try:  # a client the caller already made in this process
            client = distributed.get_client()
        except ValueError:
            pass
        else:
            yield sum(client.nthreads().values())
            return
    t0 = time.monotonic()
    if address is None:
        client = distributed.Client(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                    processes=True, dashboard_address=":0")  # any free port, never a clash
    else:
        _probe("dask", address, timeout)
        left = max(0.5, timeout - (time.monotonic() - t0))
        fail = (f"backend 'dask': cannot reach the Dask scheduler at {address}: it accepts connections but gave no "
                f"answer within {timeout:g} s (--connect-timeout)")
        try:
            client = _within(left, fail, lambda: distributed.Client(address, timeout=left))
        except (OSError, TimeoutError) as exc:
            raise BackendError(f"backend 'dask': cannot reach the Dask scheduler at {address} within {timeout:g} s "
                               f"(--connect-timeout): {exc}") from None
    try:
        yield sum(client.nthreads().values())
    finally:
        client.close()


@contextlib.contextmanager
def _ray_cluster(workers: int | None, scheduler: str | None, timeout: float) -> Iterator[int]:
    """A Ray connection with joblib's ``ray`` backend registered; yields the cluster's CPUs."""
    try:
        import ray
        from ray.util.joblib import register_ray
    except ImportError as exc:
        raise BackendError("backend 'ray' needs the 'ray' package (pip install 'lanebench[ray]', or pip install "
                           "ray)") from exc
    register_ray()
    if ray.is_initialized():  # the caller's own ray.init
        yield int(ray.cluster_resources().get("CPU", 1))
        return
    address = scheduler or os.environ.get("RAY_ADDRESS")
    t0 = time.monotonic()
    if address is not None:
        _probe("ray", address, timeout)  # ray.init retries an unreachable address for minutes
    try:
        if address is None:
            ray.init(num_cpus=workers or None, include_dashboard=False)
        else:
            left = max(0.5, timeout - (time.monotonic() - t0))
            # ERROR only: ray.init's INFO line and the warning that a thread sets no SIGTERM handler are noise
            _within(left, f"backend 'ray': cannot reach the Ray cluster at {address}: it accepts connections but "
                    f"gave no answer within {timeout:g} s (--connect-timeout)",
                    lambda: ray.init(address=address, logging_level=logging.ERROR))
    except BackendError:
        raise
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise BackendError(f"backend 'ray': cannot connect to the Ray cluster at {address or 'a new local cluster'}: "
                           f"{exc}") from None
    try:
        yield int(ray.cluster_resources().get("CPU", 1))
    finally:
        ray.shutdown()
