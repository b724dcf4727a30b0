"""Fits in a pool of worker processes on this machine (loky, through joblib): pyoperon holds the
GIL for much of a search, so threads would not run fits side by side."""
from concurrent.futures import FIRST_COMPLETED, wait
from typing import Any, Iterator, Optional, Sequence, Tuple

from joblib.externals.loky import get_reusable_executor

from mbrl_symbolic.settings import cpu_count

from .base import Backend, FitError, FitJob, failure


class ProcessesBackend(Backend):
    """Runs jobs in ``n_jobs`` worker processes, reused across rounds (loky's reusable executor,
    which also replaces a worker that died).

    Args:
        n_jobs (int, optional): worker processes; None: one per core.
    """

    def __init__(self, n_jobs: Optional[int] = None):
        self.n_jobs = int(n_jobs or cpu_count())

    def run(self, jobs: Sequence[FitJob]) -> Iterator[Tuple[int, Any]]:
        executor = get_reusable_executor(max_workers=self.n_jobs, timeout=300)
        futures = {executor.submit(job.function, *job.arguments): (index, job.name) for index, job in enumerate(jobs)}
        pending = set(futures)
        try:
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in sorted(finished, key=lambda f: futures[f][0]):
                    index, name = futures[future]
                    error = future.exception()
                    if error is not None:
                        raise failure(name, error) from error
                    yield index, future.result()
        except FitError:
            for future in pending:
                future.cancel()
            raise
