"""Fits as Ray tasks, on an existing cluster or a local instance; workers need only the installed
package."""
import os
from typing import Any, Iterator, Optional, Sequence, Tuple

from mbrl_symbolic.checks import ConfigError
from mbrl_symbolic.settings import cpu_count

from .base import Backend, FitJob, failure


class RayBackend(Backend):
    """Runs each job as a Ray task of one CPU: on the cluster that Ray's ``RAY_ADDRESS``
    environment variable names (as ``ray.init()`` reads it), else on a local instance of
    ``n_jobs`` CPUs started when Ray is not running yet in this process.

    Args:
        n_jobs (int, optional): CPUs of a local instance; None: one per core.
    """

    def __init__(self, n_jobs: Optional[int] = None):
        try:
            import ray  # noqa: F401
        except ImportError as error:
            raise ConfigError("dynamics_model.backend.name=ray needs Ray: pip install 'ray>=2.9' "
                              "(or pip install 'mbrl-symbolic[ray]').") from error
        self.n_jobs = int(n_jobs or cpu_count())
        self._remote = {}

    def run(self, jobs: Sequence[FitJob]) -> Iterator[Tuple[int, Any]]:
        import ray

        if not ray.is_initialized():
            kwargs = {} if os.environ.get("RAY_ADDRESS") else {"num_cpus": self.n_jobs}
            ray.init(include_dashboard=False, log_to_driver=False, **kwargs)
        refs = {}
        for index, job in enumerate(jobs):
            remote = self._remote.setdefault(job.function, ray.remote(num_cpus=1)(job.function))
            refs[remote.remote(*job.arguments)] = (index, job.name)
        pending = list(refs)
        while pending:
            finished, pending = ray.wait(pending, num_returns=1)
            index, name = refs[finished[0]]
            try:
                result = ray.get(finished[0])
            except Exception as error:  # a task's exception, or a worker that died (Ray says which)
                for ref in pending:
                    ray.cancel(ref)
                raise failure(name, error) from error
            yield index, result

    def __getstate__(self):
        return {**self.__dict__, "_remote": {}}  # remote functions belong to one Ray session
