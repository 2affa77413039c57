"""Where scenario jobs run: in this process, in a local process pool (the default) or as Ray
tasks (the optional extra `ray`: `ray.init(address=...)` joins an existing cluster, no address
starts a local one). Each backend maps one picklable function over items and yields
(item, result, error) as jobs finish, in completion order; an exception inside a job comes
back as its `error` (formatted traceback) instead of stopping the others.
"""

from __future__ import annotations

import os
import traceback
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from typing import Any

BACKENDS = ("process", "ray")

Outcome = tuple[Any, Any, str | None]


def _init_worker() -> None:
    """One thread per worker for OpenCV and BLAS: the pool is the parallelism."""
    import cv2

    cv2.setNumThreads(1)
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def _guarded(fn: Callable, item: Any) -> tuple[Any, str | None]:
    try:
        return fn(item), None
    except Exception:  # a job's failure is data for the caller, not the end of the run
        return None, traceback.format_exc()


def _inline(fn: Callable, items: Iterable) -> Iterator[Outcome]:
    for item in items:
        yield (item, *_guarded(fn, item))


def _process(fn: Callable, items: Iterable, workers: int) -> Iterator[Outcome]:
    pending = list(items)[::-1]
    with ProcessPoolExecutor(workers, mp_context=get_context("spawn"),
                             initializer=_init_worker) as pool:
        running = {}
        while pending or running:
            while pending and len(running) < 2 * workers:  # keep a short queue per worker
                item = pending.pop()
                running[pool.submit(_guarded, fn, item)] = item
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in done:
                item = running.pop(fut)
                try:
                    yield (item, *fut.result())
                except BrokenProcessPool as e:  # a worker died (killed, out of memory)
                    for lost in [item, *running.values(), *pending[::-1]]:
                        yield lost, None, f"worker process died: {e}"
                    return


def _ray(fn: Callable, items: Iterable, workers: int, address: str | None) -> Iterator[Outcome]:
    try:
        import ray
    except ImportError:
        raise SystemExit("--backend ray needs the optional extra: pip install -e '.[ray]'"
                         ) from None
    if not ray.is_initialized():
        ray.init(address=address, num_cpus=None if address else workers)
    task = ray.remote(num_cpus=1)(_guarded)
    refs = {task.remote(fn, item): item for item in items}
    while refs:
        done, _ = ray.wait(list(refs), num_returns=1)
        for ref in done:
            item = refs.pop(ref)
            yield (item, *ray.get(ref))


def run_all(fn: Callable, items: Iterable, workers: int = 2, backend: str = "process",
            address: str | None = None) -> Iterator[Outcome]:
    """Map `fn` over `items` on `backend` with `workers` workers (1 with "process": inline)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; one of {BACKENDS}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if backend == "ray":
        return _ray(fn, items, workers, address)
    return _inline(fn, items) if workers == 1 else _process(fn, items, workers)


__all__ = ["BACKENDS", "run_all"]
