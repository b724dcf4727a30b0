"""Each experiment script in scripts/ at a tiny, CI-sized configuration: real envs, real Operon and
MLP training through MBRL-lib's trainer, real planning; checks the shape of what each one writes."""
import csv
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import List

import numpy as np
import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"
TINY = ["++overrides.symbolic_population_size=60", "++overrides.symbolic_max_evaluations=3000",
        "++overrides.symbolic_generations=30", "overrides.num_epochs_train_model=3"]
TINY_CEM = ["overrides.cem_population_size=40", "overrides.cem_num_iters=2", "algorithm.num_particles=6"]  # 240 rows: a multiple of 3 and 5 elites


def run_script(name: str, args: List[str], cwd: Path) -> subprocess.CompletedProcess:
    out = subprocess.run([sys.executable, str(SCRIPTS / name), *args], cwd=cwd, capture_output=True, text=True,
                         timeout=300, env=dict(os.environ, HYDRA_FULL_ERROR="1"))
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    return out


def rows(path: Path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_model_error_writes_rows_per_model_size_seed_and_resumes(tmp_path):
    args = ["--models", "symbolic", "mlp", "sindy", "--sizes", "10", "25", "--seeds", "0", "--eval-size", "300",
            "--out", str(tmp_path), "--overrides", *TINY]
    run_script("model_error.py", args, tmp_path)
    table = rows(tmp_path / "model_error.csv")
    assert list(table[0]) == ["model", "size", "seed", "mse", "mse_x", "mse_x_dot", "mse_theta", "mse_theta_dot",
                              "train_s", "elites"]
    assert {(r["model"], r["size"]) for r in table} == {(m, s) for m in ("symbolic", "mlp", "sindy") for s in ("10", "25")}
    for r in table:
        assert all(math.isfinite(float(r[k])) and float(r[k]) >= 0 for k in ("mse_x", "mse_theta_dot"))
        elites = [int(e) for e in r["elites"].split()]
        assert len(set(elites)) == 5 and all(0 <= e < 7 for e in elites)  # pets_cartpole's 5 of 7
    assert (tmp_path / "model_error.png").stat().st_size > 0
    assert len((tmp_path / "model_error_summary.md").read_text().splitlines()) == 2 + 2  # header + 2 sizes
    run_script("model_error.py", args, tmp_path)  # everything done: nothing is refitted or appended
    assert len(rows(tmp_path / "model_error.csv")) == 6


def test_learning_curve_evaluates_every_few_transitions(tmp_path):
    run_script("learning_curve.py", [
        "--models", "symbolic", "mlp", "--seeds", "0", "--initial-random", "5", "--eval-every", "5",
        "--max-transitions", "10", "--eval-episodes", "2", "--out", str(tmp_path),
        "--overrides", *TINY, *TINY_CEM, "overrides.trial_length=8", "overrides.planning_horizon=4"], tmp_path)
    table = rows(tmp_path / "learning_curve.csv")
    assert list(table[0]) == ["model", "seed", "transitions", "episode", "episode_return", "episode_length",
                              "train_s", "eval_s"]
    assert sorted((r["model"], r["transitions"], r["episode"]) for r in table) == sorted(
        (m, n, e) for m in ("symbolic", "mlp") for n in ("5", "10") for e in ("0", "1"))
    assert all(1 <= int(r["episode_length"]) <= 8 for r in table)  # trial_length=8
    assert (tmp_path / "learning_curve.png").stat().st_size > 0
    assert len((tmp_path / "learning_curve_summary.md").read_text().splitlines()) == 2 + 4  # 2 models x 2 points


def test_toy_mdp_reports_fraction_of_the_exact_optimum(tmp_path):
    run_script("toy_mdp.py", [
        "--models", "symbolic", "mlp", "--random-transitions", "20", "--seeds", "0", "--eval-episodes", "2",
        "--grid-step", "0.01", "--out", str(tmp_path), "--overrides", *TINY, *TINY_CEM], tmp_path)
    table = rows(tmp_path / "toy_mdp.csv")
    assert len(table) == 4 and {r["model"] for r in table} == {"symbolic", "mlp"}
    # From s0 in [-1, 1] the integer policy earns sum_k exp(k/3); |s_k| <= k + 1 bounds any policy.
    lower = sum(math.exp(k / 3) for k in range(1, 11))
    upper = sum(math.exp((k + 1) / 3) for k in range(1, 11))
    for r in table:
        assert lower - 0.1 <= float(r["optimal_return"]) <= upper
    assert len(list((tmp_path / "curves").glob("*.json"))) == 2
    assert (tmp_path / "toy_mdp.png").stat().st_size > 0
    assert len((tmp_path / "toy_mdp_summary.md").read_text().splitlines()) == 2 + 2


@pytest.mark.parametrize("s0", [0.3, -1.0, 0.0])
def test_the_toy_optimum_is_exact(s0):
    """s_k = s0 + (k steps of at most 1) can reach any point of [s0 - k, s0 + k] at step k, and the
    best point of every such window lies on one feasible path (the farthest integer plus the same
    small offset): the optimum is the sum of the windows' maxima, found here by a dense scan,
    independently of the script's dynamic program."""
    sys.path.insert(0, str(SCRIPTS))
    from toy_mdp import OptimalReturn

    from mbrl_symbolic.envs.toy_1d import toy_1d_reward

    scan = sum(toy_1d_reward(np.linspace(s0 - k, s0 + k, 400_001)).max() for k in range(1, 11))
    # On a grid of step h the maxima, flat to second order, are missed by at most (2 pi h)^2 / 2.
    assert OptimalReturn(horizon=10, h=1e-3, reach=12)(s0) == pytest.approx(scan, rel=2e-5)
def test_toy_reward_budget_prints_and_writes_each_budget(tmp_path):
    run_script("toy_reward_budget.py", [
        "--transitions", "50", "--seeds", "0", "1", "--n-threads", "1", "--out", str(tmp_path), "--budgets",
        '[{"population_size": 50, "max_evaluations": 2000}, {"population_size": 80, "max_evaluations": 3000}]'],
        tmp_path)
    table = rows(tmp_path / "budgets.csv")
    assert [(r["budget"], r["seed"]) for r in table] == [("0", "0"), ("0", "1"), ("1", "0"), ("1", "1")]
    assert all(float(r["nmse_train"]) >= 0 and r["reward_eq"] for r in table)


def test_model_selection_applies_every_rule_to_the_same_fronts(tmp_path):
    run_script("model_selection.py", ["--sizes", "30", "--seeds", "0", "--noise", "0", "0.01", "--n-test", "200",
                                      "--out", str(tmp_path), "--overrides", *TINY], tmp_path)
    table = rows(tmp_path / "model_selection.csv")
    assert {r["rule"] for r in table} == {"one_se", "best", "bic", "mdl"} and {r["noise"] for r in table} == {"0.0", "0.01"}
    assert len(table) == 2 * 7 * 4 * 4  # noise levels x members x outputs x rules
    assert all(float(r["heldout_nmse"]) >= 0 and int(r["nodes"]) >= 1 for r in table)


def test_poles_compares_the_operator_sets(tmp_path):
    # InvertedPendulum pays a constant reward: its scores must come from the outputs that vary
    run_script("poles.py", ["--envs", "pets_cartpole", "pets_inv_pendulum", "--variants", "aq", "div+rejection",
                            "--seeds", "0", "--n", "40", "--n-test", "100", "--box-points", "500", "--out", str(tmp_path),
                            "--overrides", *TINY], tmp_path)
    table = rows(tmp_path / "poles.csv")
    assert [(r["env"], r["variant"]) for r in table] == [(e, v) for e in ("pets_cartpole", "pets_inv_pendulum")
                                                       for v in ("aq", "div+rejection")]
    assert all(0 <= float(r["guarded_share"]) <= 1 and 0 < float(r["max_over_range"]) < np.inf
               and 0 <= float(r["worst_output_nmse"]) < np.inf for r in table)


def test_open_loop_scores_both_fits(tmp_path):
    run_script("open_loop.py", ["--envs", "pets_cartpole", "--seeds", "0", "--n", "40", "--steps", "3", "--n-test", "200",
                                "--out", str(tmp_path), "--overrides", *TINY,
                                "++overrides.symbolic_multistep_iterations=5"], tmp_path)
    table = rows(tmp_path / "open_loop.csv")
    assert [int(r["multistep_horizon"]) for r in table] == [1, 3]
    assert all(int(r["windows"]) > 0 and float(r["open_loop_nmse"]) >= 0 for r in table)


def test_joint_limit_lists_episode_ends_and_scores_both_operator_sets(tmp_path):
    # A stock PETS run's folder is the input: its replay buffer holds short random episodes
    pets = subprocess.run(
        [sys.executable, "-m", "mbrl_symbolic", f"root_dir={tmp_path}", "device=cpu", "overrides=pets_inv_pendulum",
         "algorithm.initial_exploration_steps=40", "+algorithm.dataset_size=100", "overrides.num_steps=2",
         "overrides.planning_horizon=3",
         *TINY, *TINY_CEM], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert pets.returncode == 0, pets.stdout[-3000:] + pets.stderr[-3000:]
    run_dir = next(tmp_path.rglob("replay_buffer.npz")).parent
    run_script("joint_limit.py", ["--run-dir", str(run_dir), "--n-test", "20", "--out", str(tmp_path / "out"),
                                  "--overrides", *TINY], tmp_path)
    ends = rows(tmp_path / "out" / "joint_limit_ends.csv")
    assert ends and all(abs(float(r["theta"])) > 0.2 for r in ends)  # random episodes end by the pole's angle
    table = rows(tmp_path / "out" / "joint_limit.csv")
    assert len(table) == 2 * 5 * 4  # operator sets x cart-position bands x observations
    assert {r["symbols"] for r in table} == {"default", "default+fmin,fmax"}
    assert all(0 <= float(r["nmse"]) < np.inf for r in table)


def test_noise_scores_calibration_and_runs_pets(tmp_path):
    run_script("noise.py", ["--parts", "nll", "pets", "--sigmas", "0.01", "--sizes", "40", "--seeds", "0",
                            "--n-test", "200", "--pets-random", "10", "--pets-steps", "6", "--out", str(tmp_path), "--overrides", *TINY,
                            "overrides.trial_length=6", *TINY_CEM], tmp_path)
    table = rows(tmp_path / "noise.csv")
    assert [r["model"] for r in table] == ["symbolic_gaussian", "gaussian_mlp_ensemble"]
    assert all(np.isfinite(float(r["nll"])) and 0 <= float(r["coverage_68"]) <= 1 for r in table)
    assert (tmp_path / "noise_pets_summary.md").read_text().count("| symbolic") == 2


def test_joblib_sweep_then_aggregate(tmp_path):
    # The console entry point as a user runs it; -m must come before the overrides.
    out = subprocess.run(
        [sys.executable, "-m", "mbrl_symbolic", "-m", f"root_dir={tmp_path}", "device=cpu", "hydra/launcher=local",
         "dynamics_model=symbolic,mlp", "seed=0,1", "overrides=pets_cartpole", "overrides.trial_length=6",
         "overrides.num_steps=12", "overrides.planning_horizon=4", *TINY, *TINY_CEM],
        cwd=tmp_path, capture_output=True, text=True, timeout=300, env=dict(os.environ, HYDRA_FULL_ERROR="1"))
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    sweep = {p.parent.parent for p in tmp_path.rglob("results.csv")}
    assert len(sweep) == 1
    sweep_dir = sweep.pop()
    run_script("aggregate.py", [str(sweep_dir), "--threshold", "6"], tmp_path)
    summary = rows(sweep_dir / "sweep_summary.csv")
    assert [r["group"] for r in summary] == ["dynamics_model=mlp", "dynamics_model=symbolic"]
    assert all(r["seeds"] == "2" for r in summary)
    assert len(rows(sweep_dir / "sweep_jobs.csv")) == 4
    assert (sweep_dir / "sweep.png").stat().st_size > 0 and (sweep_dir / "sweep_summary.md").exists()


@pytest.mark.parametrize("launcher, plugin", [("slurm", "hydra_plugins.hydra_submitit_launcher"),
                                              ("ray_local", "hydra_plugins.hydra_ray_launcher")])
def test_cluster_launcher_configs_compose(launcher, plugin):
    pytest.importorskip(plugin, reason=f"install the optional extra to use hydra/launcher={launcher}")
    from hydra import compose, initialize

    from mbrl_symbolic.config import register_resolvers

    register_resolvers()
    with initialize(version_base="1.1", config_path=None):
        cfg = compose("mbrl_symbolic", overrides=[f"hydra/launcher={launcher}"], return_hydra_config=True)
    launcher_cfg = cfg.hydra.launcher
    if launcher == "slurm":  # the plugin's values on top of submitit's own defaults
        assert "SlurmLauncher" in launcher_cfg._target_ and launcher_cfg.cpus_per_task == 4
    else:
        assert "RayLauncher" in launcher_cfg._target_ and launcher_cfg.ray.remote.num_cpus == 1
