"""Fits one after another in this process (pyoperon uses its own threads inside each fit)."""
from typing import Any, Iterator, Sequence, Tuple

from .base import Backend, FitJob, failure


class SerialBackend(Backend):
    """Runs each job in turn, here.

    Args:
        n_jobs, address: ignored (accepted for a common constructor).
    """

    sequential = True

    def __init__(self, n_jobs: int = 1, address: Any = None):
        self.n_jobs = 1

    def run(self, jobs: Sequence[FitJob]) -> Iterator[Tuple[int, Any]]:
        for index, job in enumerate(jobs):
            try:
                result = job.function(*job.arguments)
            except Exception as error:  # named and re-raised; the round stores nothing
                raise failure(job.name, error) from error
            yield index, result
