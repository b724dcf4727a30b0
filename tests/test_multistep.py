"""Constants tuned on open-loop rollouts (dynamics_model.multistep): the windows along the
trajectories, their split by time, the fine-tuning, and what a round keeps of it."""
import numpy as np
import omegaconf
import pytest

from mbrl_symbolic.expression import Expression
from mbrl_symbolic.fitting import FitSettings, canonical_rows, fit_round, multistep
from mbrl_symbolic.fitting.multistep import fine_tune, rollout_error, split_windows, windows
from mbrl_symbolic.fitting.output import mse
from mbrl_symbolic.fitting.round import out_of_bag

LINEAR = omegaconf.OmegaConf.create({"_target_": "mbrl_symbolic.regressors.SINDyRegressor", "degree": 1,
                                     "n_frequencies": 0, "threshold": 0.0})
# delta = c0 * s + c1 * a
LAW = Expression((("add",), ("mul",), ("const", -0.1), ("var", 0), ("mul",), ("const", 0.1), ("var", 1)), 2)


def trajectory(n: int, rng, decay: float = 0.9, noise: float = 0.0, s0: float = 0.0):
    """Rows [s, a] -> s' - s of s' = decay s + 0.1 a (+ process noise)."""
    s, rows = np.array([s0]), []
    for _ in range(n):
        a = rng.uniform(-1, 1, 1)
        nxt = decay * s + 0.1 * a + noise * rng.normal(size=1)
        rows.append((np.concatenate([s, a]), nxt - s))
        s = nxt
    return tuple(np.array(v) for v in zip(*rows))


def test_rollout_windows_follow_the_trajectories_and_fine_tuning_fixes_what_rollouts_see():
    rng = np.random.default_rng(0)
    x, y = trajectory(60, rng)
    order = rng.permutation(60)  # rows arrive shuffled, as the trainer's batches do
    start, actions, targets = windows(x[order], y[order], [True], horizon=5, limit=100)
    assert len(start) == 60 - 4  # every start with 4 successors
    first = [list(x[order][:, 0]).index(v) for v in start[:, 0]]
    np.testing.assert_allclose(targets[:, 0, 0], start[:, 0] + y[order][first, 0])
    wrong = LAW.with_constants([-0.3, 0.05])  # mis-set: fine-tuning on 5-step rollouts finds the law
    tuned = fine_tune([wrong], (start, actions, targets), [True], iterations=100)[0]
    np.testing.assert_allclose(tuned.constants, [-0.1, 0.1], atol=1e-6)


def test_windows_split_by_time_the_later_third_of_each_trajectory_checks():
    rng = np.random.default_rng(0)
    parts = [trajectory(60, rng, s0=1.0), trajectory(30, rng, s0=-1.0), trajectory(8, rng, s0=2.0)]
    x, y = (np.concatenate(v) for v in zip(*parts))
    order = rng.permutation(len(x))
    tune, check = split_windows(x[order], y[order], [True], horizon=5, limit=1000)
    # 60 rows: tuning windows end before row 40, checking ones start at 40 or later; 30 rows: 20 / 10;
    # 8 rows: 5 / 3, too short to check.
    assert len(tune[0]) == (40 - 4) + (20 - 4) + (5 - 4) and len(check[0]) == (20 - 4) + (10 - 4)
    later = {float(v) for v in parts[0][0][40:, 0]} | {float(v) for v in parts[1][0][20:, 0]}
    assert {float(v) for v in check[0][:, 0]} <= later
    assert not {float(v) for v in tune[0][:, 0]} & later
    assert len(split_windows(x, y, [True], horizon=5, limit=7)[1][0]) == 7


def test_the_one_step_error_in_the_loss_holds_the_constants_near_the_one_step_fit():
    rng = np.random.default_rng(0)
    x_win, y_win = trajectory(40, rng, decay=0.8)  # rollouts of another system pull c0 to -0.2
    x_one, y_one = trajectory(200, rng)  # one-step rows of the law, c0 = -0.1
    data = windows(x_win, y_win, [True], horizon=5, limit=100)
    alone = fine_tune([LAW], data, [True], iterations=100)[0]
    held = fine_tune([LAW], data, [True], iterations=100, one_step=(x_one, y_one))[0]
    assert alone.constants[0] == pytest.approx(-0.2, abs=1e-4)
    assert -0.2 + 1e-3 < held.constants[0] < -0.1 - 1e-3

    assert mse(held, (x_one, y_one[:, 0])) < mse(alone, (x_one, y_one[:, 0])) / 2


def members(rng, n: int = 90, noise: float = 0.0, k: int = 5):
    """``k`` bootstrap samples of one trajectory's ``n`` rows."""
    x, y = trajectory(n, rng, noise=noise)
    return [canonical_rows(x[i], y[i]) for i in (rng.integers(0, n, n) for _ in range(k))]


def test_a_round_tunes_on_the_trajectories_of_all_members_rows_and_keeps_the_exact_law(caplog):
    data = members(np.random.default_rng(1))
    one_step = fit_round(data, FitSettings(LINEAR, delta=(True,)), seed=0, round_index=0)
    with caplog.at_level("INFO"):
        tuned = fit_round(data, FitSettings(LINEAR, delta=(True,), multistep_horizon=5), seed=0, round_index=0)
    # a bootstrap sample breaks the chains: the windows come from the union of the members' rows
    words = caplog.text.split("multi-step constants: ")[1].split()
    n_tune, n_check = int(words[0]), int(words[3])
    assert n_tune + n_check > 2 * max(len(multistep.windows(*rows, [True], 5, 1000)[0]) for rows in data)
    for a, b in zip(tuned.members, one_step.members):  # the exact law: tuning keeps it to round-off
        np.testing.assert_allclose(a[0].constants, b[0].constants, atol=1e-6)


def test_tuned_constants_that_roll_out_worse_on_the_later_windows_are_not_kept(monkeypatch, caplog):
    # process noise: constants 0.05 off the law pass the out-of-bag one-step check (less than 2x)
    # and roll out worse on the later thirds of the trajectory
    data = members(np.random.default_rng(2), n=150, noise=0.05)
    settings = FitSettings(LINEAR, delta=(True,), multistep_horizon=5)
    one_step = fit_round(data, FitSettings(LINEAR, delta=(True,)), seed=0, round_index=0)

    def off(outputs, *args, **kwargs):  # the law with c0 = -0.05
        return [LAW.with_constants([-0.05, 0.1])]

    for (x_val, y_val), row in zip(out_of_bag(data), one_step.members):
        assert mse(off(row)[0], (x_val, y_val[:, 0])) < 2 * mse(row[0], (x_val, y_val[:, 0]))
    monkeypatch.setattr(multistep, "fine_tune", off)
    with caplog.at_level("INFO"):
        guarded = fit_round(data, settings, seed=0, round_index=0)
    assert "kept for 0 of 5 members" in caplog.text
    assert [[e.to_json() for e in row] for row in guarded.members] == \
        [[e.to_json() for e in row] for row in one_step.members]


def test_rollout_error_is_nan_without_windows_and_inf_where_a_rollout_diverges():
    rng = np.random.default_rng(0)
    x, y = trajectory(30, rng)
    data = windows(x, y, [True], horizon=5, limit=100)
    assert np.isnan(rollout_error([LAW], windows(x, y, [True], horizon=50, limit=100), [True]))
    assert rollout_error([LAW], data, [True]) < 1e-20
    assert rollout_error([LAW.with_constants([1e300, 0.1])], data, [True]) == float("inf")
