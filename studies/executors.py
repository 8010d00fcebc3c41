"""Executors: how a study's independent tasks (training jobs, episodes) run.

``serial`` runs them in this process; ``process`` on local cores (a process pool, one torch
thread per worker). Results come back in task order, so every executor gives the same results.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
from typing import Callable, Sequence, TypeVar

from tqdm import tqdm

Task = TypeVar("Task")
Result = TypeVar("Result")
EXECUTORS = ("serial", "process")


class Executor:
    """Maps a picklable function over tasks, with a progress bar, keeping the task order."""

    def __init__(self, kind: str = "serial", workers: int | None = None, progress: bool = True):
        if kind not in EXECUTORS:
            raise ValueError(f"--executor: expected one of {EXECUTORS}, got {kind!r}")
        self.kind = kind
        self.workers = max(1, workers or os.cpu_count() or 1)
        self.progress = progress

    def map(self, function: Callable[[Task], Result], tasks: Sequence[Task], description: str) -> list[Result]:
        bar = tqdm(total=len(tasks), desc=description, disable=not self.progress, leave=False)
        try:
            if self.kind == "serial" or len(tasks) <= 1 or self.workers == 1:
                results = []
                for task in tasks:
                    results.append(function(task))
                    bar.update()
                return results
            context = multiprocessing.get_context("spawn")  # no torch/CasADi state forked into workers
            with concurrent.futures.ProcessPoolExecutor(self.workers, mp_context=context,
                                                        initializer=_one_thread) as pool:
                futures = [pool.submit(function, task) for task in tasks]
                for _ in concurrent.futures.as_completed(futures):
                    bar.update()
                return [future.result() for future in futures]
        finally:
            bar.close()


def _one_thread() -> None:
    import torch

    torch.set_num_threads(1)
