"""Shared, CI-sized pieces: tiny but real regressor budgets, data from the real toy environment."""
import os
import subprocess
from pathlib import Path
from typing import List, Optional

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

import fit_seed_shift
from mbrl_symbolic.envs import Toy1DEnv
from mbrl_symbolic.expression import ARITY, OPERATORS

# Hypothesis profiles. `ci` (the default, `make test`) draws the same examples on every run, so a
# red CI means the code changed, never the draw; no deadline and no too_slow health check, since
# these 2-core machines are shared and wall time is no property of the code. `fuzz` (`make fuzz`)
# draws new examples each run and keeps failures in .hypothesis/ to replay them first. Choose
# with HYPOTHESIS_PROFILE=fuzz or pytest --hypothesis-profile=fuzz (which wins). A test's own
# @settings (max_examples, suppress_health_check) wins over both; the pinned @example cases run
# under both. A failure prints its @reproduce_failure blob.
settings.register_profile("ci", derandomize=True, database=None, deadline=None, print_blob=True, max_examples=100,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("fuzz", derandomize=False, deadline=None, print_blob=True, max_examples=1000)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))



def pytest_addoption(parser):
    parser.addoption(
        "--fit-seed-shift", type=int, default=0, metavar="N",
        help="shift the random_state of every Operon search by N (default 0: the seeds the code chose), so that "
             "the searches find other laws, as they do on another CPU; a test must pass under any shift. Reaches "
             "the fits in the pytest process (and in each pytest-xdist worker) and the CLI and script runs that "
             "tests start through conftest.run_cli, scripts_support.run_script or conftest.python_command (via "
             f"tests/shifted_launch.py and ${fit_seed_shift.ENV}). Does not reach fits in the processes and ray "
             "backends' worker processes, nor processes that tests start with a plain `python` command line.")


def pytest_configure(config):
    shift = config.getoption("fit_seed_shift")
    # The environment carries the shift to the processes that tests start (fit_seed_shift.python_command).
    if shift:
        os.environ[fit_seed_shift.ENV] = str(shift)
    else:
        os.environ.pop(fit_seed_shift.ENV, None)
    fit_seed_shift.apply(shift)


# Tests that compare fits in the backends' worker processes, which the shift does not reach, with
# fits in this process, which it does: under a shift they compare two seeds, not two backends.
UNSHIFTED_WORKER_TESTS = {"test_backends.py::test_every_backend_gives_the_serial_equations"}


def pytest_collection_modifyitems(config, items):
    if not config.getoption("fit_seed_shift"):
        return
    skip = pytest.mark.skip(reason="--fit-seed-shift does not reach the fits in the backends' worker processes")
    for item in items:
        if f"{item.path.name}::{item.originalname}" in UNSHIFTED_WORKER_TESTS:
            item.add_marker(skip)


def pytest_report_header(config):
    shift = config.getoption("fit_seed_shift")
    return f"Operon fit seeds shifted by {shift} (--fit-seed-shift)" if shift else None


python_command = fit_seed_shift.python_command

# Planning batches in tests are small; one thread keeps the 2-core CI machine predictable.
torch.set_num_threads(1)


def _seed_global_generators() -> None:
    np.random.seed(0)
    torch.manual_seed(0)


# Every module and every test starts from the same global random state, whatever ran before it in
# its process: pytest-xdist (`make test`) runs each worker's files in an order of its own.
@pytest.fixture(autouse=True, scope="module")
def _seeded_module():
    _seed_global_generators()


@pytest.fixture(autouse=True)
def _seeded_test():
    _seed_global_generators()


# Small Operon searches (well under a second each) used wherever a test needs a real fit.
TINY_OPERON = {
    "_target_": "mbrl_symbolic.regressors.OperonRegressor",
    "allowed_symbols": "add,sub,mul,aq,constant,variable,sin,cos",
    "population_size": 60,
    "generations": 30,
    "max_evaluations": 3000,
    "optimizer_iterations": 2,
    "objectives": ["r2"],
    "max_length": 20,
    "n_threads": 1,
    "max_time": 5,
    # One piece, no retries: a search of fixed cost (the shipped preset's chunks and retries are
    # OperonRegressor's defaults, tested in test_regressors.py).
    "chunks": 1,
    "retry_r2": 0.0,
    "retry_factor": 1,
}
TINY_OPERON_OVERRIDES = [
    "dynamics_model.regressor.population_size=60",
    "++dynamics_model.regressor.generations=30",
    "++dynamics_model.regressor.max_evaluations=3000",
    "++dynamics_model.regressor.chunks=1",
    "++dynamics_model.regressor.retry_r2=0.0",
    "++dynamics_model.regressor.retry_factor=1",
    "dynamics_model.regressor.n_threads=1",
]


def toy_transitions(n: int, seed: int = 0):
    """``n`` random-policy transitions of the real toy env: obs, act, next_obs, reward."""
    env = Toy1DEnv()
    rng = np.random.default_rng(seed)
    obs_l, act_l, next_l, rew_l = [], [], [], []
    obs, _ = env.reset(seed=seed)
    for _ in range(n):
        act = rng.uniform(-1, 1, size=1).astype(np.float32)
        nxt, rew, _, trunc, _ = env.step(act)
        obs_l.append(obs), act_l.append(act), next_l.append(nxt), rew_l.append(rew)
        obs = env.reset()[0] if trunc else nxt
    return (np.array(obs_l), np.array(act_l), np.array(next_l), np.array(rew_l, dtype=np.float32))


def run_cli(args: List[str], cwd: Path, timeout: int = 600, pythonpath: Optional[Path] = None
            ) -> subprocess.CompletedProcess:
    """Runs the installed console entry point as a user would, in a fresh process (with
    ``pythonpath`` on its path, for targets defined by the tests)."""
    # Without HYDRA_FULL_ERROR: the CLI must set what it needs itself.
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    if pythonpath is not None:
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(pythonpath), env.get("PYTHONPATH")]))
    return subprocess.run(
        python_command("-m", "mbrl_symbolic", f"root_dir={cwd}", "device=cpu", *args),
        cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout,
    )


def results_csv(root: Path) -> List[Path]:
    return sorted(root.rglob("results.csv"))


@st.composite
def random_trees(draw, depth=4, n_inputs=3):
    """Random valid expressions over every operator, as prefix node lists."""
    if depth == 0 or draw(st.booleans()):
        if draw(st.booleans()):
            return [("var", draw(st.integers(0, n_inputs - 1)))]
        return [("const", draw(st.floats(-5, 5, allow_nan=False)))]
    op = draw(st.sampled_from(OPERATORS))
    children = [draw(random_trees(depth=depth - 1, n_inputs=n_inputs)) for _ in range(ARITY[op])]
    return [(op,)] + [n for c in children for n in c]


# A stock PETS run on the toy MDP in seconds: few random steps, a tiny planner and tiny searches.
FAST_TOY_ARGS = ["algorithm.initial_exploration_steps=30", "overrides.num_steps=20", "overrides.cem_population_size=60",
                 "overrides.cem_num_iters=3", "overrides.num_epochs_train_model=3", *TINY_OPERON_OVERRIDES]
