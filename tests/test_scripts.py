"""Each experiment script in scripts/ at a tiny, CI-sized configuration: real envs, real Operon and
MLP training through MBRL-lib's trainer, real planning; checks the shape of what each one writes.
(The learning scripts' tests are in test_scripts_learning.py, the model studies' in test_scripts_models.py.)"""
import os
import subprocess
import sys

import numpy as np
import pytest

from scripts_support import SCRIPTS, TINY, TINY_CEM, rows, run_script


def _inv_pendulum_pets(root, dynamics_model: str, *extra: str):
    """A tiny stock PETS run's folder: its replay buffer holds short random episodes, and the model of
    its last round is saved there."""
    pets = subprocess.run(
        [sys.executable, "-m", "mbrl_symbolic", f"root_dir={root}", "device=cpu", "overrides=pets_inv_pendulum",
         f"dynamics_model={dynamics_model}", "algorithm.initial_exploration_steps=40", "+algorithm.dataset_size=100",
         "overrides.num_steps=2", "overrides.planning_horizon=3",
         *TINY, *TINY_CEM, *extra], cwd=root, capture_output=True, text=True, timeout=300)
    assert pets.returncode == 0, pets.stdout[-3000:] + pets.stderr[-3000:]
    return next(root.rglob("replay_buffer.npz")).parent


@pytest.fixture(scope="module")
def inv_pendulum_run(tmp_path_factory):
    return _inv_pendulum_pets(tmp_path_factory.mktemp("pets"), "symbolic", "seed=3")


@pytest.fixture(scope="module")
def inv_pendulum_mlp_run(tmp_path_factory):
    # MBRL-lib's pets_inv_pendulum.yaml gives the MLP an octal learning rate (99); the CLI refuses it.
    return _inv_pendulum_pets(tmp_path_factory.mktemp("pets_mlp"), "gaussian_mlp_ensemble", "overrides.model_lr=0.00143")


def test_joint_limit_lists_episode_ends_and_scores_the_saved_model_and_both_operator_sets(tmp_path, inv_pendulum_run):
    run_script("joint_limit.py", [f"measure.run_dir={inv_pendulum_run}", "measure.n_test=20",
                                  f"measure.out={tmp_path / 'out'}", f"root_dir={tmp_path / 'exp'}", *TINY], tmp_path)
    ends = rows(tmp_path / "out" / "joint_limit_ends.csv")
    assert ends and all(abs(float(r["theta"])) > 0.2 for r in ends)  # random episodes end by the pole's angle
    table = rows(tmp_path / "out" / "joint_limit.csv")
    assert len(table) == 3 * 5 * 4  # the run's model and two operator sets x cart-position bands x observations
    assert {r["symbols"] for r in table} == {"saved", "default", "default+fmin,fmax"}
    assert all(0 <= float(r["nmse"]) < np.inf for r in table)
    summary = (tmp_path / "out" / "joint_limit_summary.md").read_text().splitlines()[2:]
    assert len(summary) == 3 * 5 and all(line.startswith("| 3 |") for line in summary)  # named by the run's seed


def test_undescribed_rows_scores_a_saved_runs_laws_on_its_buffer(tmp_path, inv_pendulum_run):
    out = run_script("undescribed_rows.py", [f"measure.run_dir={inv_pendulum_run}", f"measure.out={tmp_path / 'out'}",
                                             f"root_dir={tmp_path / 'exp'}"], tmp_path).stdout
    table = tmp_path / "out" / "undescribed_rows.csv"  # written when some law leaves rows undescribed
    table = rows(table) if table.exists() else []
    named = sorted({r["output"] for r in table})
    assert named or "every law describes the" in out
    for name in named:  # one row per input, each range inside the buffer's
        own = [r for r in table if r["output"] == name]
        assert [r["input"] for r in own] == ["x", "theta", "x_dot", "theta_dot", "force"]
        assert all(0 < float(r["rows_fraction"]) <= 1 and 1 <= int(r["members_named"]) <= int(r["members"])
                   and float(r["all_low"]) <= float(r["rows_low"]) <= float(r["rows_high"]) <= float(r["all_high"])
                   for r in own)
        assert f"{name}': " in out


def test_planner_ceiling_plans_on_the_simulator_with_the_stock_agent(tmp_path):
    run_script("planner_ceiling.py", ["seed=0", "measure.episodes=2", "measure.max_steps=15", f"measure.out={tmp_path}",
                                      f"root_dir={tmp_path / 'exp'}", "overrides=pets_inv_pendulum",
                                      "overrides.planning_horizon=5", *TINY_CEM], tmp_path)
    table = rows(tmp_path / "planner_ceiling.csv")
    assert [r["episode"] for r in table] == ["0", "1"]
    for r in table:
        assert 0 < int(r["steps"]) <= 15 and float(r["return"]) == int(r["steps"])  # 1 per step, as the env pays
        assert (r["terminated"] == "True") == (int(r["steps"]) < 15)


def test_planner_ceilings_objective_is_the_env_itself():
    # Each action sequence's total, from the simulator's rollout, against stepping the env: they agree
    # step for step, except the terminating step, which MBRL-lib's reward function pays 0 and the env 1.
    check = """
import numpy as np, torch, mbrl.env.reward_fns, _common, planner_ceiling
cfg = _common.compose(["overrides=pets_inv_pendulum", "seed=0", "device=cpu"])
env, term_fn, _, _ = _common.random_data(cfg, 0, 0)
objective = planner_ceiling.simulator_objective(env, term_fn, mbrl.env.reward_fns.inverted_pendulum)
obs, _ = env.reset(seed=3)
actions = torch.as_tensor(np.random.default_rng(0).uniform(-0.5, 0.5, (6, 30, 1)), dtype=torch.float32)
totals = objective(obs, actions)
for total, sequence in zip(totals, actions):
    env.reset(seed=3)
    env.unwrapped.set_state(obs[:2], obs[2:])
    paid, ended = 0.0, False
    for action in sequence:
        _, reward, ended, _, _ = env.step(action.numpy())
        paid += reward
        if ended:
            break
    assert float(total) == paid - ended, (float(total), paid, ended)
print("ends", sum(float(t) < 30 for t in totals))
"""
    out = subprocess.run([sys.executable, "-c", check], cwd=SCRIPTS, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert "ends 0" not in out.stdout  # some sequences tip the pole, so the termination is checked too


@pytest.mark.parametrize("run", ["inv_pendulum_run", "inv_pendulum_mlp_run"])
def test_step_response_rolls_each_elite_and_the_env_from_the_same_state(tmp_path, run, request):
    run_dir = request.getfixturevalue(run)
    run_script("step_response.py", [f"measure.run_dir={run_dir}", "measure.steps=30", f"measure.out={tmp_path}",
                                    f"root_dir={tmp_path / 'exp'}"], tmp_path)
    table = rows(tmp_path / "step_response.csv")
    # One action dimension: zero and its two bounds; no action twice.
    assert sorted({r["action"] for r in table}) == ["all high", "all low", "zero"]
    for action in ("zero", "all high", "all low"):
        by_source = {}
        for r in table:
            if r["action"] == action:
                by_source.setdefault(r["source"], []).append(r)
        assert len(by_source) == 1 + 5  # the env and the 5 elites
        starts = {tuple(r[f"obs_{d}"] for d in range(4)) for run in by_source.values() for r in run[:1]}
        assert len(starts) == 1
        env = by_source.pop("env")
        # InvertedPendulum pays 1 per step; full force tips the pole past 0.2 rad well within 30 steps.
        assert all(float(r["reward"]) == 1.0 for r in env[1:])
        if action != "zero":
            assert len(env) < 31
        for member in by_source.values():
            assert len(member) == 31
            running = [r["running"] == "True" for r in member]
            assert running == sorted(running, reverse=True)  # once ended, a member stays ended
            assert all(float(r["reward"]) == 0.0 for r, on in zip(member[1:], running[1:]) if not on)
    assert "furthest observation" in (tmp_path / "step_response_summary.md").read_text()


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
    run_script("aggregate.py", [f"measure.folders={sweep_dir}", "measure.threshold=6"], tmp_path)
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
