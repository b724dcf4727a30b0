"""Fits one after another in this process (pyoperon uses its own threads inside each fit)."""
from typing import Any, Iterator, Sequence, Tuple

from .base import Backend, FitJob, failure


class SerialBackend(Backend):
    """Runs each job in turn, here."""

    sequential = True

    def run(self, jobs: Sequence[FitJob]) -> Iterator[Tuple[int, Any]]:
        for index, job in enumerate(jobs):
            try:
                result = job.function(*job.arguments)
            except Exception as error:  # named and re-raised; the round stores nothing
                raise failure(job.name, error) from error
            yield index, result
