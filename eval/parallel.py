"""One way to run an evaluation over images: in this process, or in spawned worker processes, in input order."""

from __future__ import annotations

import multiprocessing
from typing import Callable, Iterable, Sequence, TypeVar

from amateur_drawings.util.progress import progress_bar

Item = TypeVar("Item")
Result = TypeVar("Result")


def ordered_flat_map(function: Callable[[Item], Iterable[Result]], items: Sequence[Item],
                     initializer: Callable[..., None], job: object, workers: int,
                     chunks_per_worker: int = 8, desc: str = "evaluate", unit: str = "img") -> list[Result]:
    """``function`` over ``items`` (each call returns a list), concatenated in ``items`` order, with progress
    (``desc``, ``unit``) through :func:`amateur_drawings.util.progress.progress_bar`.

    ``initializer(job)`` prepares this process (``workers`` <= 1) or, as ``initializer(job, True)``, each spawned
    worker (``True``: run single-threaded, one process per core). The result does not depend on ``workers``."""
    results: list[Result] = []
    with progress_bar(total=len(items), desc=desc, unit=unit) as bar:
        if workers <= 1 or len(items) <= 1:
            initializer(job)
            for item in items:
                results.extend(function(item))
                bar.update(1)
            return results
        context = multiprocessing.get_context("spawn")
        chunksize = max(1, len(items) // (chunks_per_worker * workers))
        with context.Pool(min(workers, len(items)), initializer=initializer, initargs=(job, True)) as pool:
            for part in pool.imap(function, items, chunksize=chunksize):
                results.extend(part)
                bar.update(1)
    return results
