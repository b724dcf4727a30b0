"""Stock MBRL-lib PETS (mbrl.algorithms.pets.train) end to end through the console entry point,
on the toy MDP, cartpole_continuous and a gymnasium MuJoCo env, sized for CI."""
import csv
import json

import pytest
import sympy

from conftest import TINY_OPERON_OVERRIDES, results_csv, run_cli

SMALL_TOY = [
    "algorithm.initial_exploration_steps=30", "overrides.num_steps=20",
    "overrides.cem_population_size=60", "overrides.cem_num_iters=3", "overrides.num_epochs_train_model=3",
]
SMALL_CARTPOLE = [
    "overrides=pets_cartpole", "overrides.trial_length=15", "overrides.num_steps=15",
    "overrides.cem_population_size=40", "overrides.planning_horizon=5", "overrides.cem_num_iters=2",
    "algorithm.num_particles=7", "overrides.num_epochs_train_model=3",
]


def _rows(root):
    files = results_csv(root)
    assert len(files) == 1, files
    with open(files[0]) as f:
        rows = list(csv.DictReader(f))
    assert rows and {"env_step", "episode_reward"} <= set(rows[0])
    return files[0].parent, rows


def _check(out):
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]


def test_mlp_pets_on_toy_1d_writes_results(tmp_path):
    _check(run_cli(["dynamics_model=mlp", *SMALL_TOY], tmp_path))
    run_dir, rows = _rows(tmp_path)
    assert float(rows[-1]["env_step"]) == 20
    assert (run_dir / "model.pth").exists()


def test_symbolic_pets_on_toy_1d_writes_results_and_equations(tmp_path):
    out = run_cli([*SMALL_TOY, *TINY_OPERON_OVERRIDES], tmp_path)
    _check(out)
    run_dir, rows = _rows(tmp_path)
    assert len(rows) == 2  # two 10-step episodes
    report = json.loads((run_dir / "equations.json").read_text())
    assert report["fit_rounds"] == 2  # freq_train_model=10: a round before each episode
    assert {"s'", "reward"} == set(report["members"][0]["equations"])
    assert (run_dir / "symbolic_ensemble.json").exists() and (run_dir / "replay_buffer.npz").exists()
    assert "member" in out.stdout + out.stderr and "equations" in out.stdout + out.stderr


def test_sindy_pets_on_toy_1d(tmp_path):
    _check(run_cli(["dynamics_model=sindy", *SMALL_TOY], tmp_path))
    run_dir, _ = _rows(tmp_path)
    assert (run_dir / "equations.md").exists()


def test_symbolic_pets_on_cartpole(tmp_path):
    _check(run_cli(["dynamics_model=symbolic", *SMALL_CARTPOLE, *TINY_OPERON_OVERRIDES], tmp_path))
    run_dir, rows = _rows(tmp_path)
    report = json.loads((run_dir / "equations.json").read_text())
    assert len(report["members"][0]["equations"]) == 4  # rewards are given on cartpole
    assert len(report["elite_models"]) == 5  # num_elites of MBRL-lib's pets_cartpole


def test_symbolic_pets_on_mujoco_inverted_pendulum(tmp_path):
    """MBRL-lib's pets_inv_pendulum (gymnasium MuJoCo, learned reward, its own termination fn)."""
    args = ["dynamics_model=symbolic", "overrides=pets_inv_pendulum",
            "overrides.num_steps=25", "algorithm.initial_exploration_steps=20",
            # One fit: gym envs keep their own 1000-step limit, and a good controller keeps the pole up.
            "overrides.freq_train_model=1000",
            "overrides.cem_population_size=40", "overrides.planning_horizon=5", "overrides.cem_num_iters=2",
            "algorithm.num_particles=4", *TINY_OPERON_OVERRIDES]
    _check(run_cli(args, tmp_path))
    run_dir, _ = _rows(tmp_path)
    report = json.loads((run_dir / "equations.json").read_text())
    assert len(report["members"][0]["equations"]) == 5  # 4 next-state equations and the reward
    # The env pays exactly 1 per step: every member learned that law, not a fit to noise.
    assert all(float(sympy.sympify(m["equations"]["reward"])) == 1.0 for m in report["members"])


def test_stock_gaussian_mlp_pets_on_cartpole(tmp_path):
    _check(run_cli(["dynamics_model=gaussian_mlp_ensemble", *SMALL_CARTPOLE], tmp_path))
    _rows(tmp_path)


@pytest.mark.parametrize("dynamics_model", ["gaussian_mlp_ensemble", "symbolic"])
def test_mbpo_on_cartpole(tmp_path, dynamics_model):
    args = ["algorithm=mbpo", "overrides=mbpo_cartpole", f"dynamics_model={dynamics_model}",
            "overrides.num_steps=200", "overrides.epoch_length=100", "algorithm.initial_exploration_steps=100",
            "overrides.num_sac_updates_per_step=1", "overrides.effective_model_rollouts_per_step=20",
            "overrides.freq_train_model=100", *TINY_OPERON_OVERRIDES]
    if dynamics_model != "symbolic":
        args = [a for a in args if "dynamics_model.regressor" not in a]
    _check(run_cli(args, tmp_path))
    _rows(tmp_path)
