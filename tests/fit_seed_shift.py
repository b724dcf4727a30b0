"""``--fit-seed-shift=N`` (tests/conftest.py): every Operon search of the tests seeded N further on.

Operon's searches find other laws on other CPUs (other vector units, other round-off), so a test
that holds for the laws one machine's searches found may fail on the next. With the seeds shifted,
the searches of this machine find other laws too: a test that holds under several shifts asserts
what the code guarantees, not what one search found.

The shift reaches the fits of the pytest process (each pytest-xdist worker runs conftest too) and,
through ``MBRL_SYMBOLIC_TEST_FIT_SEED_SHIFT`` and :func:`python_command`, the CLI and script runs
that tests start in a fresh Python process.
"""
import functools
import os
import sys
from pathlib import Path
from typing import List

ENV = "MBRL_SYMBOLIC_TEST_FIT_SEED_SHIFT"
LAUNCHER = Path(__file__).resolve().parent / "shifted_launch.py"


def shift() -> int:
    """The shift the current process's tests run under (0: the seeds the code chose)."""
    return int(os.environ.get(ENV) or 0)


def apply(n: int) -> None:
    """Shifts the ``random_state`` of every ``OperonRegressor.fit`` in this process by ``n``.

    The class is patched, not an instance: Hydra builds each fit's regressor from its dotted path,
    so every fit meets the patched class. The attribute is shifted for the fit only, so that a
    regressor's parameters read as they were set.
    """
    from mbrl_symbolic.regressors.operon import OperonRegressor

    if n == 0 or hasattr(OperonRegressor.fit, "fit_seed_shift"):
        return
    original = OperonRegressor.fit

    @functools.wraps(original)
    def fit(self, X, y, eval_set=None):
        seed = self.random_state
        self.random_state = None if seed is None else seed + n  # an unseeded search stays unseeded
        try:
            return original(self, X, y, eval_set=eval_set)
        finally:
            self.random_state = seed

    fit.fit_seed_shift = n
    OperonRegressor.fit = fit


def python_command(*args: str) -> List[str]:
    """``[python, *args]`` (``-m MODULE ...`` or ``SCRIPT ...``), through :mod:`shifted_launch`
    when the fits' seeds are shifted; exactly what a user runs when they are not."""
    if shift() == 0:
        return [sys.executable, *args]
    return [sys.executable, str(LAUNCHER), *args]
