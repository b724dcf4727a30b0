"""The learning scripts (model error, learning curve, toy MDP) at a tiny, CI-sized configuration."""
import math
import subprocess
import sys

from scripts_support import SCRIPTS, TINY, TINY_CEM, run_script, sweep_rows


def test_model_error_writes_rows_per_model_size_seed_resumes_and_aggregates(tmp_path):
    out = tmp_path / "out"
    grid = ["measure.size=10,25", "seed=0", "measure.eval_size=300", f"measure.out={out}",
            f"root_dir={tmp_path / 'exp'}"]
    sweeps = [["-m", "dynamics_model=symbolic,mlp,sindy", *grid, *TINY]]
    for args in sweeps:
        run_script("model_error.py", args, tmp_path)
    table = sweep_rows(out)
    assert len(table) == 6
    assert list(table[0]) == ["model", "size", "seed", "mse", "mse_x", "mse_x_dot", "mse_theta", "mse_theta_dot",
                              "train_s", "spread_rank", "elites", "mse_laws", "residual_outputs"]
    assert all(list(r) == list(table[0]) for r in table)
    assert {(r["model"], r["size"]) for r in table} == {(m, s) for m in ("symbolic", "mlp", "sindy") for s in (10, 25)}
    for r in table:
        assert r["seed"] == 0
        assert all(math.isfinite(r[k]) and r[k] >= 0 for k in ("mse", "mse_x", "mse_theta_dot"))
        assert len(set(r["elites"])) == 5 and all(0 <= e < 7 for e in r["elites"])  # pets_cartpole's 5 of 7
        assert -1 <= r["spread_rank"] <= 1
    assert len(list(out.glob("eval_set_*/replay_buffer.npz"))) == 1  # one evaluation set for every job
    assert (out / "model_error.png").stat().st_size > 0
    assert len((out / "model_error_summary.md").read_text().splitlines()) == 2 + 2  # header + 2 sizes
    assert len((out / "model_error_spread_summary.md").read_text().splitlines()) == 2 + 2
    files = sorted((out / "rows").iterdir())
    for args in sweeps:
        again = run_script("model_error.py", args, tmp_path)  # everything done: nothing is refitted or added
        assert sorted((out / "rows").iterdir()) == files and again.stdout.count("'mse'") == 0
    assert len(sweep_rows(out)) == 6
    summary = (out / "model_error_summary.md").read_text()
    run_script("aggregate.py", ["measure.script=model_error", f"measure.folders=[{out}]", f"measure.out={tmp_path / 'all'}"],
               tmp_path)
    assert (tmp_path / "all" / "model_error_summary.md").read_text() == summary


def test_a_script_refuses_a_config_the_cli_refuses(tmp_path):
    # MBRL-lib's pets_inv_pendulum.yaml writes model_lr 00143, octal 99: an MLP trained at that rate
    # scored 1e30 here, so the scripts run the CLI's checks before building a model.
    out = subprocess.run([sys.executable, str(SCRIPTS / "model_error.py"), "dynamics_model=mlp", "measure.size=10",
                          "measure.eval_size=50", f"measure.out={tmp_path / 'out'}", "overrides=pets_inv_pendulum",
                          f"hydra.run.dir={tmp_path / 'run'}"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert out.returncode != 0 and not (tmp_path / "out" / "rows").exists()
    assert "overrides.model_lr=99" in out.stderr and "pass overrides.model_lr=0.00143" in out.stderr

def test_learning_curve_evaluates_every_few_transitions(tmp_path):
    out = tmp_path / "out"
    run_script("learning_curve.py", [
        "-m", "dynamics_model=symbolic,mlp", "seed=0", "measure.initial_random=5", "measure.eval_every=5",
        "measure.max_transitions=10", "measure.eval_episodes=2", f"measure.out={out}", f"root_dir={tmp_path / 'exp'}",
        *TINY, *TINY_CEM, "overrides.trial_length=8", "overrides.planning_horizon=4"], tmp_path)
    table = sweep_rows(out)
    assert all(list(r) == ["model", "seed", "transitions", "episode", "episode_return", "episode_length",
                           "train_s", "eval_s"] for r in table)
    assert sorted((r["model"], r["transitions"], r["episode"]) for r in table) == sorted(
        (m, n, e) for m in ("symbolic", "mlp") for n in (5, 10) for e in (0, 1))
    assert all(r["seed"] == 0 for r in table)
    assert all(1 <= r["episode_length"] <= 8 for r in table)  # trial_length=8
    assert (out / "learning_curve.png").stat().st_size > 0
    assert len((out / "learning_curve_summary.md").read_text().splitlines()) == 2 + 4  # 2 models x 2 points


def test_toy_mdp_reports_fraction_of_the_exact_optimum(tmp_path):
    out = tmp_path / "out"
    run_script("toy_mdp.py", [
        "-m", "dynamics_model=symbolic,mlp", "measure.size=20", "seed=0", "measure.eval_episodes=2",
        "measure.grid_step=0.01", f"measure.out={out}", f"root_dir={tmp_path / 'exp'}", *TINY, *TINY_CEM], tmp_path)
    table = sweep_rows(out)
    assert len(table) == 4 and {r["model"] for r in table} == {"symbolic", "mlp"}
    assert all(list(r) == ["model", "random_transitions", "seed", "episode", "start_state", "episode_return",
                           "optimal_return", "fraction_of_optimal", "reward_nmse_extrapolation", "train_s"]
               for r in table)
    # From s0 in [-1, 1] the integer policy earns sum_k exp(k/3); |s_k| <= k + 1 bounds any policy.
    lower = sum(math.exp(k / 3) for k in range(1, 11))
    upper = sum(math.exp((k + 1) / 3) for k in range(1, 11))
    for r in table:
        assert lower - 0.1 <= r["optimal_return"] <= upper
    assert len(list((out / "curves").glob("*.json"))) == 2
    assert (out / "toy_mdp.png").stat().st_size > 0
    assert len((out / "toy_mdp_summary.md").read_text().splitlines()) == 2 + 2
