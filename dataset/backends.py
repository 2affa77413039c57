"""Where scenario jobs run: in this process, in a local process pool (the default) or as Ray
tasks (the optional extra `ray`: `ray.init(address=...)` joins an existing cluster, no address
starts a local one). Each backend maps one picklable function over items and yields
(item, result, error) as jobs finish, in completion order; an exception inside a job comes
back as its `error` (formatted traceback) instead of stopping the others.

The process pool gives each worker one item at a time and keeps items of one `group` (e.g. the
town of a scenario job) on the workers that ran that group before, so that what a worker
caches per group (a town's map, its static geometry) is built by as few workers as possible
(`Affinity`). Where an item runs never changes its result. Workers come from a fork server
where the platform has one: the server imports the job's module once, and each worker is forked
from it with that module loaded (about 2 s for the pool instead of 3-6 s for two spawned workers,
each importing the simulator); elsewhere they are spawned. Not a plain fork of this process: a
lock held by one of its threads (Ray's, gRPC's) at the fork hangs the worker.
"""

from __future__ import annotations

import os
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Hashable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_all_start_methods, get_context
from multiprocessing.context import BaseContext
from typing import Any

BACKENDS = ("process", "ray")

Outcome = tuple[Any, Any, str | None]
Group = Callable[[Any], Hashable]


def _start_method(fn: Callable) -> BaseContext:
    """The fork server, preloading the module of `fn` (a function or a functools.partial of
    one), where the platform has one (Linux, macOS); else spawn (Windows)."""
    if "forkserver" not in get_all_start_methods():
        return get_context("spawn")
    ctx = get_context("forkserver")
    ctx.set_forkserver_preload([getattr(fn, "func", fn).__module__])
    return ctx


ORPHAN_POLL_S = 1.0  # how often a worker checks that the process that started it is alive


def _init_worker(owner: int) -> None:
    """One thread per worker for OpenCV and BLAS: the pool is the parallelism. A daemon
    thread ends the worker once `owner` (the pid of the process that made the pool) is gone,
    however it died (kill -9, the OOM killer): no orphan keeps simulating."""
    import cv2

    cv2.setNumThreads(1)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    threading.Thread(target=_watch_owner, args=(owner,), daemon=True).start()


def _watch_owner(owner: int) -> None:
    while True:
        time.sleep(ORPHAN_POLL_S)
        try:
            os.kill(owner, 0)
        except ProcessLookupError:
            os._exit(1)


def _guarded(fn: Callable, item: Any) -> tuple[Any, str | None]:
    try:
        return fn(item), None
    except Exception:  # a job's failure is data for the caller, not the end of the run
        return None, traceback.format_exc()


def _in_worker(fn: Callable, item: Any) -> tuple[int, Any, str | None]:
    """`_guarded` in a pool worker, with the worker's process id."""
    return (os.getpid(), *_guarded(fn, item))


class Affinity:
    """Which pending item a free worker runs next: the first (in item order) of a group that
    worker ran before; else of a group no worker has taken yet; else of the group with the
    most items left (the first such group on a tie). Without `group` every item is its own
    group, so items go out in order."""

    def __init__(self, items: Iterable, group: Group | None = None):
        self.left: dict[Hashable, deque] = {}  # group -> its pending items, in item order
        for k, item in enumerate(items):
            self.left.setdefault(k if group is None else group(item), deque()).append(item)
        self.ran: dict[int, set[Hashable]] = {}  # worker id -> the groups it ran
        self.taken: set[Hashable] = set()

    def __len__(self) -> int:
        return sum(len(q) for q in self.left.values())

    def pending(self) -> list:
        """The items not taken yet, in group order."""
        return [item for q in self.left.values() for item in q]

    def done(self, worker: int, item_group: Hashable) -> None:
        """`worker` ran an item of `item_group`."""
        self.ran.setdefault(worker, set()).add(item_group)

    def take(self, worker: int | None) -> tuple[Hashable, Any]:
        """(group, item) for `worker` (None: a worker not known yet) to run next."""
        ran = self.ran.get(worker, set())
        keys = list(self.left)
        key = next((k for k in keys if k in ran), None)
        if key is None:
            key = next((k for k in keys if k not in self.taken), None)
        if key is None:
            key = max(keys, key=lambda k: len(self.left[k]))
        q = self.left[key]
        item = q.popleft()
        if not q:
            del self.left[key]
        self.taken.add(key)
        return key, item


def _inline(fn: Callable, items: Iterable) -> Iterator[Outcome]:
    for item in items:
        yield (item, *_guarded(fn, item))


def _process(fn: Callable, items: Iterable, workers: int, group: Group | None,
             retry: bool = True) -> Iterator[Outcome]:
    """The pool (module docstring). A worker that dies (killed, out of memory) breaks the
    pool and loses every item running then; which of them killed it is unknown, so they are
    rerun one at a time in a pool of one worker (`retry`): the innocent finish, and one that
    kills its worker again comes back as failed. The other items go on in a new pool."""
    plan = Affinity(items, group)
    while plan:
        lost = yield from _pool_run(fn, plan, workers)
        if retry:
            yield from _process(fn, lost, 1, None, retry=False)
        else:
            for item in lost:
                yield item, None, "worker process died twice while running it"


def _pool_run(fn: Callable, plan: Affinity, workers: int) -> Iterator[Outcome]:
    """Run `plan` on one pool until it is done (returns []) or the pool breaks (returns the
    items that were running or being handed over; the rest stay in `plan`)."""
    with ProcessPoolExecutor(workers, mp_context=_start_method(fn), initializer=_init_worker,
                             initargs=(os.getpid(),)) as pool:
        running: dict[Future, tuple[Hashable, Any]] = {}  # future -> (group, item)

        def submit(worker: int | None) -> Any:
            """Hand the next item to the pool; the item itself when the pool is broken."""
            key, item = plan.take(worker)
            try:
                running[pool.submit(_in_worker, fn, item)] = key, item
            except BrokenProcessPool:  # it broke since the last result came back
                return item
            return None

        def lost(*items: Any) -> list:
            return [*items, *(it for _, it in running.values())]

        while plan and len(running) < workers:
            if (refused := submit(None)) is not None:
                return lost(refused)
        while running:
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in done:
                key, item = running.pop(fut)
                try:
                    worker, result, err = fut.result()
                except BrokenProcessPool:  # a worker died: every running future is lost
                    return lost(item)
                plan.done(worker, key)
                if plan and (refused := submit(worker)) is not None:
                    yield item, result, err
                    return lost(refused)
                yield item, result, err
    return []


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
            address: str | None = None, group: Group | None = None) -> Iterator[Outcome]:
    """Map `fn` over `items` on `backend` with `workers` workers (1 with "process": inline).
    group: an item's group for the process pool's scheduling (module docstring; Ray and
    inline runs ignore it)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; one of {BACKENDS}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if backend == "ray":
        return _ray(fn, items, workers, address)
    return _inline(fn, items) if workers == 1 else _process(fn, items, workers, group)


__all__ = ["BACKENDS", "Affinity", "run_all"]
