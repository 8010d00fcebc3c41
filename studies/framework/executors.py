"""Executors: how a study's independent tasks (training jobs, episodes) run.

``serial`` runs them in this process, with one torch thread as a worker has; ``process`` on local
cores (a process pool, one torch thread per worker). Results come back in task order, so every
executor gives the same results.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import multiprocessing
import os
import pickle
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence, TypeVar

from tqdm import tqdm

from dcil_opt.atomic import write_atomic

Task = TypeVar("Task")
Result = TypeVar("Result")
EXECUTORS = ("serial", "process", "dask")


class Executor:
    """Maps a picklable function over tasks, with a progress bar, keeping the task order.

    ``process``: a pool of local worker processes, started on the first map and kept for the
    next ones until :meth:`close` (a study uses one pool for all its phases, and a worker builds
    each structure's solvers once); a pool whose worker died is replaced and the unfinished tasks
    run again (``retries`` times). ``dask``: the dask.distributed cluster at
    ``scheduler`` (its workers need this package installed), or a LocalCluster of ``workers``
    processes; dask retries a task whose worker died.
    """

    def __init__(self, kind: str = "serial", workers: int | None = None, progress: bool = True,
                 scheduler: str | None = None, retries: int = 2, serial_when_one_worker: bool = True):
        if kind not in EXECUTORS:
            raise ValueError(f"--executor: expected one of {EXECUTORS}, got {kind!r}")
        if scheduler is not None and kind != "dask":
            raise ValueError("--scheduler: only with --executor dask")
        self.kind, self.scheduler, self.retries = kind, scheduler, retries
        self.workers = max(1, workers or os.cpu_count() or 1)
        self.progress = progress
        # One worker runs the tasks in this process (no pool to start) unless told otherwise: the
        # runtime study's speed-up compares a pool of one worker process with a pool of two.
        self.serial_when_one_worker = serial_when_one_worker
        self._pool: concurrent.futures.ProcessPoolExecutor | None = None

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def close(self) -> None:
        """Shut the worker processes down (a later map starts new ones)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def _worker_pool(self) -> concurrent.futures.ProcessPoolExecutor:
        if self._pool is None:
            context = multiprocessing.get_context("spawn")  # no torch/CasADi state forked into workers
            self._pool = concurrent.futures.ProcessPoolExecutor(self.workers, mp_context=context,
                                                                initializer=_start_worker, initargs=(os.getpid(),))
        return self._pool

    def map(self, function: Callable[[Task], Result], tasks: Sequence[Task], description: str) -> list[Result]:
        bar = tqdm(total=len(tasks), desc=description, disable=not self.progress, leave=False)
        try:
            if self.kind == "dask":
                return self._dask(function, tasks, bar)
            if self.kind == "serial" or len(tasks) <= 1 or (self.workers == 1 and self.serial_when_one_worker):
                results = []
                with _torch_threads(1):  # as in a worker: results must not depend on this machine's cores
                    for task in tasks:
                        results.append(function(task))
                        bar.update()
                return results
            return self._processes(function, tasks, bar)
        finally:
            bar.close()

    def _processes(self, function, tasks, bar) -> list:
        done: dict[int, Any] = {}
        for attempt in range(self.retries + 1):
            pending = [i for i in range(len(tasks)) if i not in done]
            try:
                pool = self._worker_pool()
                futures = {pool.submit(function, tasks[i]): i for i in pending}
                for future in concurrent.futures.as_completed(futures):
                    done[futures[future]] = future.result()
                    bar.update()
                break
            except concurrent.futures.process.BrokenProcessPool:
                self._pool = None  # a worker died: the pool cannot run anything more; the next try starts anew
                if attempt == self.retries:
                    raise
            except BaseException:
                self.close()  # e.g. a task raised or Ctrl-C: leave no worker running
                raise
        return [done[i] for i in range(len(tasks))]

    def _dask(self, function, tasks, bar) -> list:
        from dask.distributed import Client, LocalCluster, as_completed

        cluster = None
        if self.scheduler is None:
            cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
        client = Client(self.scheduler if cluster is None else cluster)
        try:
            client.run(_one_thread)
            futures = client.map(function, list(tasks), pure=False, retries=self.retries)
            for _ in as_completed(futures):
                bar.update()
            return client.gather(futures)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


def _one_thread() -> None:
    import torch

    torch.set_num_threads(1)


PARENT_POLL_S = 1.0  # how often a worker checks that the process that started it still runs


def _start_worker(parent: int) -> None:
    """A pool worker's start: one torch thread, and a watch on its parent. A study killed from
    outside (SIGTERM, SIGKILL) cannot shut its pool down, and its workers would run their tasks
    (minutes of training) to the end as orphans; a worker whose parent is gone exits instead."""
    _one_thread()
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True, name="parent-watch").start()


def _exit_with_parent(parent: int) -> None:
    while os.getppid() == parent:  # an orphan is re-parented (to init or a subreaper)
        time.sleep(PARENT_POLL_S)
    os._exit(1)


@contextlib.contextmanager
def _torch_threads(threads: int) -> Iterator[None]:
    """torch's intra-op threads set to ``threads`` inside the block, restored after. A driving
    network's plan moves by ~1e-8 between 1 and 2 threads, which results.json would show."""
    import torch

    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


@dataclass(frozen=True)
class PersistedTask:
    """A task whose result is kept in ``path`` once finished (for resuming an interrupted study)."""

    function: Callable[[Any], Any]
    task: Any
    path: str


def run_persisted(job: PersistedTask) -> Any:
    """The stored result of ``job`` if it finished before, else run it and store the result
    atomically (a temporary file renamed into place: never a partial file under the final name)."""
    path = Path(job.path)
    if path.exists():
        try:
            with path.open("rb") as stream:
                return pickle.load(stream)
        except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ValueError):
            pass  # damaged: run again
    result = job.function(job.task)
    write_atomic(path, pickle.dumps(result))
    return result
