"""The fit-backend protocol: run independent jobs, return their results in order.

A job is a plain function applied to plain, picklable arguments (a member's rows, the regressor's
config, a seed), so any backend can run it anywhere the package is installed; its result depends
only on its arguments, so every backend and worker count gives the same equations. A job that
fails, or whose worker dies, raises one :class:`FitError` naming the job; the round then stores
nothing.
"""
import abc
from typing import Any, Callable, Iterator, List, Sequence, Tuple

Job = Tuple[str, Callable[..., Any], Tuple[Any, ...]]  # (name, function, arguments)


class FitError(RuntimeError):
    """A fit of a training round failed; the message names it (member and output) and the cause."""


class Backend(abc.ABC):
    """Runs a round's jobs. ``run`` yields ``(index, result)`` pairs in any order; ``map`` collects
    them in job order."""

    n_jobs: int = 1

    @abc.abstractmethod
    def run(self, jobs: Sequence[Job]) -> Iterator[Tuple[int, Any]]:
        """Yields each job's index and result as it finishes; raises :class:`FitError`."""

    def map(self, jobs: Sequence[Job], done: Callable[[int], None] = lambda i: None) -> List[Any]:
        results: List[Any] = [None] * len(jobs)
        for index, result in self.run(jobs):
            results[index] = result
            done(index)
        return results

    def close(self) -> None:
        """Releases workers the backend started (nothing for backends without workers)."""


def failure(name: str, error: BaseException) -> FitError:
    return FitError(f"{name} failed: {type(error).__name__}: {error}")


def make_backend(name: str, n_jobs: int = 1, address: Any = None) -> Backend:
    from . import BACKENDS

    return BACKENDS[name](n_jobs=n_jobs, address=address)
