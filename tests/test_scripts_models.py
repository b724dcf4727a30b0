"""The model studies (noise, laws beyond the data) at a tiny, CI-sized configuration."""
import subprocess
import sys

import numpy as np

from scripts_support import SCRIPTS, TINY, TINY_CEM, TINY_SYMBOLIC, run_script, sweep_rows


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


def test_noise_at_sigma_zero_scores_an_env_whose_observation_is_not_its_state(tmp_path):
    # InvertedPendulum-v4 takes no process noise; at sigma 0 the noise models state the model's own error.
    out = tmp_path / "out"
    run_script("noise.py", ["-m", "measure.part=nll", "measure.sigma=0", "seed=0", "overrides=pets_inv_pendulum",
                            "measure.size=40", "measure.n_test=200", f"measure.out={out}",
                            f"root_dir={tmp_path / 'exp'}", *TINY], tmp_path)
    (row,) = sweep_rows(out)
    assert row["sigma"] == 0 and np.isfinite(row["nll"]) and 0 <= row["coverage_68"] <= 1


def test_new_initial_conditions_scores_both_starts_of_each_system_and_selection(tmp_path):
    out = tmp_path / "out"
    run_script("new_initial_conditions.py", ["-m", "seed=0", "measure.system=spring,pendulum", "measure.steps=40",
                                             "dynamics_model.selection.holdout=shell,out_of_bag", f"measure.out={out}",
                                             f"root_dir={tmp_path / 'exp'}", *TINY_SYMBOLIC], tmp_path)
    table = sweep_rows(out)
    named = "+ pool + div,exp,log"  # pooled candidates, and the default's operators in every other search
    assert sorted((r["system"], r["selection"]) for r in table) == [
        ("pendulum", f"out_of_bag {named}"), ("pendulum", f"shell {named}"), ("spring", f"out_of_bag {named}"),
        ("spring", f"shell {named}")]
    for r in table:
        assert r["r2_same_start"] <= 1 and r["r2_new_start"] <= 1
        assert r["holds_new_start"] == (r["r2_new_start"] >= 0.9)
    spring = [r for r in table if r["system"] == "spring"]
    assert all(r["holds_same_start"] and r["holds_new_start"] for r in spring), spring  # a linear law extrapolates
    summary = (out / "new_initial_conditions_summary.md").read_text()
    assert summary.count("| spring |") == 2 and f"| **all** |  |  | shell {named} |" in summary
    assert "| **physics** |" in summary and "| **trigonometric** |" in summary  # the totals per field and law


def test_operator_cost_times_each_operator_set_against_the_smooth_set_on_the_same_rows(tmp_path):
    out = tmp_path / "out"
    run_script("operator_cost.py", ["-m", "seed=0", "measure.system=spring", "measure.steps=40",
                                    "measure.extra=none,div", f"measure.out={out}", f"root_dir={tmp_path / 'exp'}",
                                    *TINY_SYMBOLIC], tmp_path)
    table = sweep_rows(out)
    assert sorted((r["extra"], r["output"]) for r in table) == [("div", 0), ("div", 1), ("none", 0), ("none", 1)]
    assert all(r["seconds"] > 0 and r["heldout_nmse"] >= 0 and r["nodes"] >= 1 for r in table)
    summary = (out / "operator_cost_summary.md").read_text().splitlines()
    assert summary[2].startswith("| none | 2 |") and "| 1.00 |" in summary[2] and summary[3].startswith("| div | 2 |")


def test_textbook_laws_compares_each_printed_law_with_the_odes_own(tmp_path):
    out = tmp_path / "out"
    run_script("textbook_laws.py", ["-m", "seed=0", "measure.system=michaelis_menten", "measure.steps=40",
                                    f"measure.out={out}", f"root_dir={tmp_path / 'exp'}", *TINY_SYMBOLIC], tmp_path)
    table = sweep_rows(out)
    assert [(r["output"], r["textbook"]) for r in table] == [("x0", "0.05*a - 1.5*x0/(x0 + 0.8) + 0.1"),
                                                             ("x1", "1.5*x0/(x0 + 0.8)")]
    assert all(r["printed"] for r in table)
    summary = (out / "textbook_laws_summary.md").read_text()
    assert "| michaelis_menten | x1 | rational |" in summary and "| all | 2 outputs |" in summary
    # The comparison itself: one law in other forms is equal, a constant off in its third digit is not.
    check = """
import sympy, textbook_laws as t
x, k = sympy.symbols("x0 x1", real=True)
assert t.same_law(1.5 - 1.2 / (x + 0.8), 1.5 * x / (0.8 + x)) and t.same_law(1.5004 * x / (x + 0.80004), 1.5 * x / (x + 0.8))
assert not t.same_law(1.5 * x / (x + 0.81), 1.5 * x / (x + 0.8))
assert t.same_law(sympy.exp(20 * k / (k + 20)), sympy.exp(k / (1 + k / 20))) and not t.same_law(sympy.exp(k / 1.1), sympy.exp(k))
assert t.same_law(0.5 * x * sympy.log(10 / x), 0.5 * x * (sympy.log(10) - sympy.log(x)))
assert t.same_law(1 / (1 + sympy.exp(-10 * x - 1)), 1 / (1 + sympy.exp(-(10.0 * x + 1.0))))
assert t.same_law(t.parsed("(1.0 - x0)/(x0 + 1.16e-6)"), t.parsed("-1.0 + 1/x0"))  # a constant below the 3rd digit
assert t.same_law(t.parsed("(0.16 - 2.8*x0)/(2*x0 + 1.6)"), t.parsed("-1.5*x0/(x0 + 0.8) + 0.1"))  # other scales, one fraction
assert t.same_law(t.parsed("x0 - x1 + x1/(x0 + 1) + 1.2e-6*x1"), t.parsed("x0*(1 - x1/(x0 + 1))"))  # a term below the 3rd digit
assert not t.same_law(t.parsed("x0 - x1 + x1/(x0 + 1) + 1.2e-3*x1"), t.parsed("x0*(1 - x1/(x0 + 1))"))
assert not t.same_law(t.parsed("(1.0 - x0)/(x0 + 1.16e-3)"), t.parsed("-1.0 + 1/x0"))
"""
    done = subprocess.run([sys.executable, "-c", check], cwd=SCRIPTS, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]


def test_second_round_times_both_rounds_and_counts_the_laws_kept(tmp_path):
    out = tmp_path / "out"
    run_script("second_round.py", ["-m", "seed=0", "measure.first=30", "measure.more=30", f"measure.out={out}",
                                   f"root_dir={tmp_path / 'exp'}", *TINY_SYMBOLIC], tmp_path)
    (row,) = sweep_rows(out)
    assert row["env"] == "toy_1d" and row["laws"] == 7 * 2 and 0 <= row["kept"] <= row["laws"]
    assert row["first_s"] > 0 and row["second_s"] > 0
    assert abs(row["ratio"] * row["first_s"] - row["second_s"]) <= 0.01  # the ratio of the rounded seconds
    assert "| toy_1d | 0 |" in (out / "second_round_summary.md").read_text()


def test_residual_learners_scores_the_laws_alone_and_each_learner_on_the_same_fit(tmp_path):
    out = tmp_path / "out"
    run_script("residual_learners.py", ["seed=0", "overrides=pets_cartpole", "measure.size=80", "measure.eval_size=200",
                                        "++dynamics_model.regressor.max_length=5", "dynamics_model.residual.hid_sizes=[8]",
                                        f"measure.out={out}",
                                        f"root_dir={tmp_path / 'exp'}", *TINY_SYMBOLIC], tmp_path)
    table = sweep_rows(out)
    assert [r["learner"] for r in table] == ["laws alone", "mlp", "trees"]
    assert all(np.isfinite(r["L"]) and r["L"] >= 0 for r in table)
    assert table[2]["outputs"] == 7 * 4  # trees on every output of every member (4 observations, no reward)
    assert (out / "residual_learners_summary.md").read_text().count("| cartpole_continuous |") == 3
