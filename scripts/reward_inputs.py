"""Would a learned reward law hold the control cost if it saw the next state?

With `overrides.learned_rewards=true` and `dynamics_model.variables.reward_over_next_state=false`
the model predicts the reward from the state and the action, like every other output (the default
searches it over the next observation too, results section 21). A MuJoCo locomotion reward is
mostly the velocity reached over the step, a function of the *next* state, with a control cost in
the actions beside it (HalfCheetah-v4: forward velocity - 0.1 sum(a^2)). From (s, a) the velocity part is only partly predictable, so its
error can swamp the control cost, and the law chosen "within noise" leaves the cost out (results
section 19: the planner then sees no cost in large actions).

For each environment, collect `--transitions` random-policy transitions and `--eval` others, hold
out the shell as a round does, and search the reward with the plugin's own search
(`fitting.fit_output`, the shipped regressor and selection) twice: on (s, a), and on (s, a, s') with the true next state (s' written n0, n1, ...). The second law is
scored twice: with the true next state, and with the next state a member would predict (s_k plus
the searched law of observation k's change from (s, a), for each k the law reads: "predicted s'").
Prints each law, its NMSE on the evaluation rows, and how much of the control cost it holds: the
law's change on the evaluation rows when the actions are set to zero (s and s' kept), against the
env's own control cost there (gymnasium's weight, `CTRL_COST`), as a slope (1: the whole cost; 0:
none) and an R2. `--out` gets the CSV.

    .venv/bin/python scripts/reward_inputs.py [--envs gym___HalfCheetah-v4 gym___Hopper-v4] [--seeds 0 1 2]
"""
import argparse
import pathlib
import time

import numpy as np
import sympy
import torch

import _common
from mbrl_symbolic.algebra import size, to_sympy
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.fitting import FitSettings, fit_output
from mbrl_symbolic.fitting.output import mse, values
from mbrl_symbolic.fitting.round import shell_split

# gymnasium's control-cost weights (the reward's -w sum(a^2) term) of the v4 locomotion envs
CTRL_COST = {"gym___HalfCheetah-v4": 0.1, "gym___Hopper-v4": 0.001, "gym___Walker2d-v4": 0.001,
             "gym___Swimmer-v4": 1e-4}


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=["gym___HalfCheetah-v4", "gym___Hopper-v4"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--transitions", type=int, default=1000)
    parser.add_argument("--eval", type=int, default=5000)
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("exp/reward_inputs.csv"))
    parser.add_argument("--override", action="append", default=[], help="extra Hydra override (the regressor's budget)")
    args = parser.parse_args()
    unknown = [env for env in args.envs if env not in CTRL_COST]
    if unknown:
        parser.error(f"no control-cost weight known for {', '.join(unknown)}: add gymnasium's to CTRL_COST "
                     f"(known: {', '.join(CTRL_COST)})")
    return args


def transitions(cfg, n: int, seed: int):
    """(obs, act, next_obs, reward) of n random-policy transitions."""
    _, _, _, buffer = _common.random_data(cfg, n, seed)
    data = buffer.get_all()
    return [np.asarray(v, dtype=np.float64) for v in (data.obs, data.act, data.next_obs, data.rewards)]


def searched(x: np.ndarray, t: np.ndarray, n_obs: int, settings: FitSettings, seed: int):
    """The shipped search's law for targets ``t`` on rows ``x``, the shell held out; and its seconds."""
    (inner,), shell = shell_split([(x, t[:, None])], 0.2, n_obs)
    start = time.perf_counter()
    fit = fit_output(inner[0], inner[1][:, 0], settings, seed, beyond=(shell[0], shell[1][:, 0]))
    return fit.expression, time.perf_counter() - start


def predicted_next_state(law: Expression, train, eval_obs: np.ndarray, eval_act: np.ndarray,
                         settings: FitSettings, seed: int) -> np.ndarray:
    """The next states of the evaluation rows as a member would predict them for ``law`` (over
    (s, a, s')): s_k plus the searched law of observation k's change from (s, a), for each k the
    law uses (the others are left at s_k: the law does not read them)."""
    obs, act, nxt = train
    n_obs, n_in = obs.shape[1], obs.shape[1] + act.shape[1]
    predicted = eval_obs.copy()
    for k in range(n_obs):
        if ("var", n_in + k) in law.nodes:
            delta, _ = searched(np.c_[obs, act], nxt[:, k] - obs[:, k], n_obs, settings, seed)
            predicted[:, k] += values(delta, np.c_[eval_obs, eval_act])
    return predicted


def main() -> None:
    args = parse_args()
    torch.set_num_threads(1)
    table = []
    for env in args.envs:
        cfg = _common.compose(["overrides=pets_inv_pendulum", f"overrides.env={env}", "device=cpu",
                               "overrides.term_fn=no_termination", "overrides.learned_rewards=true", *args.override])
        settings = FitSettings(regressor=cfg.dynamics_model.regressor)
        print(f"{env}: torch threads 1, Operon n_threads {cfg.dynamics_model.regressor.n_threads}", flush=True)
        for seed in args.seeds:
            obs, act, nxt, rew = transitions(cfg, args.transitions, seed)
            e_obs, e_act, e_nxt, e_rew = transitions(cfg, args.eval, seed + 12345)
            n_obs, n_act = obs.shape[1], act.shape[1]
            names = sympy.symbols([*(f"s{i}" for i in range(n_obs)), *(f"a{i}" for i in range(n_act)),
                                   *(f"n{i}" for i in range(n_obs))])
            direct, direct_s = searched(np.c_[obs, act], rew, n_obs, settings, seed)
            after, after_s = searched(np.c_[obs, act, nxt], rew, n_obs, settings, seed)
            start = time.perf_counter()
            e_pred = predicted_next_state(after, (obs, act, nxt), e_obs, e_act, settings, seed)
            predicted_s = after_s + time.perf_counter() - start
            # label: (the law, its searches' seconds, its evaluation rows)
            laws = {"s,a": (direct, direct_s, np.c_[e_obs, e_act]),
                    "s,a,s'": (after, after_s, np.c_[e_obs, e_act, e_nxt]),
                    "s,a,predicted s'": (after, predicted_s, np.c_[e_obs, e_act, e_pred])}
            true_cost = -CTRL_COST[env] * (e_act ** 2).sum(axis=1)
            for label, (expr, seconds, x_eval) in laws.items():
                nmse = mse(expr, (x_eval, e_rew)) / float(np.var(e_rew))
                zeroed = x_eval.copy()
                zeroed[:, n_obs:n_obs + n_act] = 0.0  # the actions only: s and s' stay
                change = values(expr, x_eval) - values(expr, zeroed)
                slope = float(change @ true_cost / (true_cost @ true_cost))
                r2 = 1.0 - float(np.mean((change - true_cost) ** 2) / np.var(true_cost))
                law = to_sympy(expr, names[:expr.n_inputs]).evalf(3)
                table.append({"env": env, "seed": seed, "inputs": label, "seconds": round(seconds, 1),
                              "eval_nmse": nmse, "ctrl_slope": slope, "ctrl_r2": r2, "nodes": size(expr),
                              "law": str(law)})
                print(f"  seed {seed} {label:16s} {seconds:6.1f} s  eval NMSE {nmse:.3g}  control cost held: slope "
                      f"{slope:.2f}, R2 {r2:.2f}  ({size(expr)} nodes) {law}", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    _common.append_rows(args.out, table, list(table[0]))


if __name__ == "__main__":
    main()
