"""The model studies (model selection, open-loop error, noise, a reward law's inputs) at a tiny, CI-sized
configuration."""
import numpy as np

from scripts_support import TINY, TINY_CEM, TINY_SYMBOLIC, rows, run_script, sweep_rows


def test_model_selection_applies_every_rule_to_the_same_fronts(tmp_path):
    out = tmp_path / "out"
    run_script("model_selection.py", ["-m", "seed=0", "measure.size=30", "measure.noise=0,0.01", "measure.n_test=200",
                                      f"measure.out={out}", f"root_dir={tmp_path / 'exp'}", *TINY_SYMBOLIC], tmp_path)
    table = sweep_rows(out)
    assert {r["rule"] for r in table} == {"one_se", "best", "bic", "mdl"} and {r["noise"] for r in table} == {0.0, 0.01}
    assert len(table) == 2 * 7 * 4 * 4  # noise levels x members x outputs x rules
    assert all(r["size_n"] == 30 and r["seed"] == 0 for r in table)
    assert all(r["heldout_nmse"] >= 0 and r["nodes"] >= 1 for r in table)
    summary = (out / "model_selection_summary.md").read_text().splitlines()
    assert len(summary) == 2 + 2 * 2  # noise levels x velocities, written when the multirun ended


def test_open_loop_scores_both_fits(tmp_path):
    out = tmp_path / "out"
    run_script("open_loop.py", ["-m", "seed=0", "dynamics_model.multistep.horizon=1,3", "measure.steps=3",
                                "measure.n=40", "measure.n_test=200", f"measure.out={out}", f"root_dir={tmp_path / 'exp'}",
                                *TINY_SYMBOLIC, "dynamics_model.multistep.iterations=5"], tmp_path)
    table = sweep_rows(out)
    assert sorted(r["multistep_horizon"] for r in table) == [1, 3]
    assert all(r["env"] == "pets_cartpole" and r["system"] == "cartpole_continuous" and r["steps"] == 3 for r in table)
    assert all(r["windows"] > 0 and r["open_loop_nmse"] >= 0 for r in table)
    summary = (out / "open_loop_summary.md").read_text()
    assert "3-step open-loop NMSE" in summary and summary.count("| cartpole_continuous |") == 2


def test_noise_scores_calibration_and_runs_pets(tmp_path):
    out, common = tmp_path / "out", ["measure.sigma=0.01", "seed=0", f"measure.out={tmp_path / 'out'}",
                                     f"root_dir={tmp_path / 'exp'}", "overrides.trial_length=6"]
    run_script("noise.py", ["-m", "measure.part=nll", "dynamics_model=symbolic_gaussian,gaussian_mlp_ensemble",
                            "measure.size=40", "measure.n_test=200", *common, *TINY], tmp_path)
    run_script("noise.py", ["-m", "measure.part=pets", "dynamics_model=symbolic_gaussian,symbolic",
                            "measure.pets_random=10", "measure.pets_steps=6", *common, *TINY_SYMBOLIC, *TINY_CEM], tmp_path)
    table = sweep_rows(out)
    nll = [r for r in table if r["part"] == "nll"]
    assert sorted(r["model"] for r in nll) == ["gaussian_mlp_ensemble", "symbolic_gaussian"]
    assert all(np.isfinite(r["nll"]) and 0 <= r["coverage_68"] <= 1 for r in nll)
    assert sorted(r["model"] for r in table if r["part"] == "pets") == ["symbolic", "symbolic_gaussian"]
    assert len(table) == 4
    assert [line.split(" | ")[2] for line in (out / "noise_summary.md").read_text().splitlines()[2:]] == \
        ["symbolic_gaussian", "gaussian_mlp_ensemble"]
    assert (out / "noise_pets_summary.md").read_text().count("| symbolic") == 2


def test_new_initial_conditions_scores_both_starts_of_each_system_and_selection(tmp_path):
    out = tmp_path / "out"
    run_script("new_initial_conditions.py", ["-m", "seed=0", "measure.system=spring,pendulum", "measure.steps=40",
                                             "dynamics_model.selection.pool=true,false", f"measure.out={out}",
                                             f"root_dir={tmp_path / 'exp'}", *TINY_SYMBOLIC], tmp_path)
    table = sweep_rows(out)
    assert sorted((r["system"], r["selection"]) for r in table) == [
        ("pendulum", "shell"), ("pendulum", "shell + pool"), ("spring", "shell"), ("spring", "shell + pool")]
    for r in table:
        assert r["r2_same_start"] <= 1 and r["r2_new_start"] <= 1
        assert r["holds_new_start"] == (r["r2_new_start"] >= 0.9)
    spring = [r for r in table if r["system"] == "spring"]
    assert all(r["holds_same_start"] and r["holds_new_start"] for r in spring), spring  # a linear law extrapolates
    summary = (out / "new_initial_conditions_summary.md").read_text()
    assert summary.count("| spring |") == 2 and "| **all** | shell + pool |" in summary


def test_reward_inputs_searches_the_reward_on_both_input_sets(tmp_path):
    out = tmp_path / "reward_inputs.csv"
    run_script("reward_inputs.py", ["--envs", "gym___HalfCheetah-v4", "--seeds", "0", "--transitions", "60",
                                    "--eval", "80", "--out", str(out),
                                    *(a for o in TINY_SYMBOLIC[:3] for a in ("--override", o))], tmp_path)
    table = rows(out)
    assert [r["inputs"] for r in table] == ["s,a", "s,a,s'", "s,a,predicted s'"]
    assert table[1]["law"] == table[2]["law"]  # one law, scored on the true and on the predicted next state
    assert all(np.isfinite(float(r[k])) for r in table for k in ("eval_nmse", "ctrl_slope", "ctrl_r2"))
    assert all(int(r["nodes"]) >= 1 and r["law"] for r in table)
    assert not any(f"n{i}" in table[0]["law"] for i in range(17))  # (s, a) has no next state to use
