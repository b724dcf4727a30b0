"""The fit-backend protocol: run independent jobs, return their results in order.

A job (:class:`FitJob`) is a plain function applied to plain, picklable arguments (a member's
rows, the regressor's config, a seed), so any backend can run it anywhere the package is installed;
its result depends only on its arguments, so every backend and worker count gives the same
equations. A job that fails, or whose worker dies, raises one :class:`FitError` naming the job; the
round then stores nothing.
"""
import abc
from dataclasses import dataclass
from typing import Any, Callable, Iterator, List, Sequence, Tuple


@dataclass(frozen=True)
class FitJob:
    """One fit of a round: ``function(*arguments)``, named (member and output) in errors.

    Attributes:
        name: e.g. ``member 2 x_dot``.
        function: a module-level function, so that worker processes can unpickle it.
        arguments: its positional arguments, all picklable.
    """

    name: str
    function: Callable[..., Any]
    arguments: Tuple[Any, ...]


class FitError(RuntimeError):
    """A fit of a training round failed; the message names it (member and output) and the cause."""


class Backend(abc.ABC):
    """Runs a round's jobs. ``run`` yields ``(index, result)`` pairs in any order; ``map`` collects
    them in job order.

    Attributes:
        n_jobs: jobs that run at the same time.
        sequential: whether jobs run one after another, each after the last one finished, so
            that a round can build each job just before it runs and give it what is left of the
            round's time; otherwise jobs run ``n_jobs`` at a time and each gets a fixed share.
    """

    n_jobs: int = 1
    sequential: bool = False

    @abc.abstractmethod
    def run(self, jobs: Sequence[FitJob]) -> Iterator[Tuple[int, Any]]:
        """Yields each job's index and result as it finishes; raises :class:`FitError`."""

    def map(self, jobs: Sequence[FitJob], done: Callable[[int], None] = lambda i: None) -> List[Any]:
        """Every job's result, in job order; ``done(index)`` is called as each one finishes."""
        results: List[Any] = [None] * len(jobs)
        for index, result in self.run(jobs):
            results[index] = result
            done(index)
        return results

    def close(self) -> None:
        """Releases workers the backend started (nothing for backends without workers)."""


def failure(name: str, error: BaseException) -> FitError:
    """The :class:`FitError` of job ``name`` failing with ``error``."""
    return FitError(f"{name} failed: {type(error).__name__}: {error}")


def make_backend(name: str) -> Backend:
    """The backend ``name`` (a key of :data:`mbrl_symbolic.backends.BACKENDS`), with one worker
    per core where it runs fits side by side."""
    from . import BACKENDS

    return BACKENDS[name]()
