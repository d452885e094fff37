"""Spreading independent jobs over local processes or an existing Ray cluster.

A job is a module-level function and its arguments, all picklable (scenario file paths and
JSON documents rather than live Drake objects). Results come back in the order of the
jobs, so what is assembled from them does not depend on where or when each job ran: the
same seeds give the same results with one process, several, or Ray.

Worker processes are started with "spawn" (Drake's threads do not survive a fork) and keep
what is expensive to build (a world, a planning scene) in a per-process cache between jobs.
"""

import concurrent.futures
import multiprocessing
import os
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

T = TypeVar("T")

# Per-process cache of expensive objects (worlds, recorders), keyed by what built them.
_CACHE: dict[Any, Any] = {}


def cached(key: Any, build: Callable[[], T]) -> T:
    """The object cached in this process under `key`, built on first use."""
    if key not in _CACHE:
        _CACHE[key] = build()
    return _CACHE[key]


def _call(job: tuple[Callable[..., T], tuple[Any, ...]]) -> T:
    fn, args = job
    return fn(*args)


def run_jobs(
    fn: Callable[..., T],
    jobs: Sequence[tuple[Any, ...]],
    *,
    workers: int = 1,
    ray_address: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[T]:
    """fn(*args) for every args in `jobs`, in order.

    Args:
        fn: a module-level function (it is pickled by reference).
        jobs: the arguments of each call.
        workers: local processes (1: run in this process).
        ray_address: an existing Ray cluster to run on ("auto", "ray://host:10001", or
            "local" to start one on this machine); overrides `workers`.
        progress: called as progress(done, total) as results arrive.

    Raises:
        ValueError: workers < 1.
        RuntimeError: Ray was asked for but is not installed (pip install 'grounded-goals[cluster]').
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers={workers!r} must be an integer >= 1")
    total = len(jobs)
    if ray_address is not None:
        return _run_on_ray(fn, jobs, ray_address, progress)
    if workers == 1 or total <= 1:
        results = []
        for k, args in enumerate(jobs):
            results.append(fn(*args))
            if progress is not None:
                progress(k + 1, total)
        return results
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=min(workers, total), mp_context=context) as pool:
        futures = [pool.submit(_call, (fn, tuple(args))) for args in jobs]
        done = 0
        for _ in concurrent.futures.as_completed(futures):
            done += 1
            if progress is not None:
                progress(done, total)
        return [f.result() for f in futures]


def _run_on_ray(
    fn: Callable[..., T], jobs: Sequence[tuple[Any, ...]], address: str, progress: Callable[[int, int], None] | None
) -> list[T]:
    try:
        import ray
    except ImportError:
        raise RuntimeError(
            "--ray needs Ray, an optional extra: pip install 'grounded-goals[cluster]'"
        ) from None
    started = False
    if not ray.is_initialized():
        # Workers import the project from the same checkout as this process.
        runtime_env = {"env_vars": {"PYTHONPATH": os.pathsep.join(filter(None, [_project_root(), os.environ.get("PYTHONPATH")]))}}
        if address == "local":
            ray.init(num_cpus=os.cpu_count(), include_dashboard=False, runtime_env=runtime_env,
                     log_to_driver=False)
        else:
            ray.init(address=address, runtime_env=runtime_env, log_to_driver=False)
        started = True
    try:
        remote = ray.remote(_call)
        refs = [remote.remote((fn, tuple(args))) for args in jobs]
        if progress is not None:
            pending, done = list(refs), 0
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                done += len(ready)
                progress(done, len(refs))
        return ray.get(refs)
    finally:
        if started:
            ray.shutdown()


def _project_root() -> str:
    from executor import PROJECT_ROOT

    return str(PROJECT_ROOT)
