"""A round's fits as jobs on a backend, each seeded from where it sits in the round and given its
share of the round's time."""
import sys
import time
from typing import Any, Callable, List, Optional, Sequence, Tuple

import numpy as np
import tqdm

from mbrl_symbolic.backends import Backend, FitJob

from .output import whole_seconds

# (name, the job's arguments once its max_time is known)
Specs = List[Tuple[str, Callable[[Optional[int]], tuple]]]


def fit_seed(seed: int, member: int, output: int, round_index: int) -> int:
    """The random state of fit (``member``, ``output``) in round ``round_index`` of run ``seed``."""
    return int(np.random.SeedSequence([seed, member, output, round_index]).generate_state(1)[0])


def run_jobs(specs: Sequence[Tuple[str, Callable[[Optional[int]], tuple]]], function: Callable[..., Any],
             backend: Backend, seconds: Optional[float], deadline: Optional[float], desc: str,
             progress: Optional[bool]) -> List[Any]:
    """``function(*arguments(max_time))`` for each ``(name, arguments)`` of ``specs``, on
    ``backend``, in order. A sequential backend gives each job what is left until ``deadline``
    shared among the jobs left; a parallel one gives each a fixed share of ``seconds``
    (``n_jobs`` at a time); None: no time limit."""
    def job(i: int, max_time: Optional[int]) -> FitJob:
        return FitJob(specs[i][0], function, specs[i][1](max_time))

    with tqdm.tqdm(total=len(specs), desc=desc, unit="fit", leave=False,
                   disable=(not sys.stderr.isatty()) if progress is None else not progress) as bar:
        if backend.sequential:  # built one at a time, so each sees the time left
            results = []
            for i, (name, _) in enumerate(specs):
                bar.set_postfix_str(name)
                max_time = None if deadline is None else whole_seconds((deadline - time.perf_counter()) / (len(specs) - i))
                results.extend(backend.map([job(i, max_time)]))
                bar.update()
            return results
        share = None if seconds is None else whole_seconds(min(seconds, seconds * backend.n_jobs / max(1, len(specs))))
        return backend.map([job(i, share) for i in range(len(specs))], done=lambda i: bar.update())
