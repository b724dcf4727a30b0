"""Would a learned reward law hold the control cost if it saw the next state?

With `overrides.learned_rewards=true` the model predicts the reward from the state and the action,
like every other output. A MuJoCo locomotion reward is mostly the velocity reached over the step,
a function of the *next* state, with a control cost in the actions beside it (HalfCheetah-v4:
forward velocity - 0.1 sum(a^2)). From (s, a) the velocity part is only partly predictable, so its
error can swamp the control cost, and the law chosen "within noise" leaves the cost out (results
section 19: the planner then sees no cost in large actions).

For each environment, collect `--transitions` random-policy transitions and `--eval` others, hold
out the shell as a round does, and search the reward with the plugin's own search
(`fitting.fit_output`, the shipped regressor and selection) twice: on (s, a), as the model does
today, and on (s, a, s') with the true next state (s' written n0, n1, ...). Prints each law, its NMSE on the evaluation
rows, and how much of the control cost it holds: on the evaluation rows, the law's change when
the actions are set to zero (s and s' kept) against the env's own control cost there (the weight
is the env's, `--ctrl-cost`), as a slope (1: the whole cost; 0: none) and an R2. `--out` gets the CSV.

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
from mbrl_symbolic.evaluation import compile_expression
from mbrl_symbolic.fitting import FitSettings, fit_output
from mbrl_symbolic.fitting.output import mse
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
    return parser.parse_args()


def transitions(cfg, n: int, seed: int):
    """(obs, act, next_obs, reward) of n random-policy transitions."""
    _, _, _, buffer = _common.random_data(cfg, n, seed)
    data = buffer.get_all()
    return [np.asarray(v, dtype=np.float64) for v in (data.obs, data.act, data.next_obs, data.rewards)]


def values(expr, x: np.ndarray) -> np.ndarray:
    constants = torch.tensor(expr.constants, dtype=torch.float64)
    with torch.no_grad():
        return compile_expression(expr, 0)(torch.as_tensor(x), constants).numpy()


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
            true_cost = -CTRL_COST[env] * (e_act ** 2).sum(axis=1)
            for label, x, x_eval in (("s,a", np.c_[obs, act], np.c_[e_obs, e_act]),
                                     ("s,a,s'", np.c_[obs, act, nxt], np.c_[e_obs, e_act, e_nxt])):
                (inner,), shell = shell_split([(x, rew[:, None])], 0.2, n_obs)
                start = time.perf_counter()
                fit = fit_output(inner[0], inner[1][:, 0], settings, seed, beyond=(shell[0], shell[1][:, 0]))
                seconds = time.perf_counter() - start
                nmse = mse(fit.expression, (x_eval, e_rew)) / float(np.var(e_rew))
                zeroed = x_eval.copy()
                zeroed[:, n_obs:n_obs + n_act] = 0.0
                change = values(fit.expression, x_eval) - values(fit.expression, zeroed)
                slope = float(change @ true_cost / (true_cost @ true_cost))
                r2 = 1.0 - float(np.mean((change - true_cost) ** 2) / np.var(true_cost))
                names = [*(f"s{i}" for i in range(n_obs)), *(f"a{i}" for i in range(n_act)),
                         *(f"n{i}" for i in range(n_obs))]
                law = to_sympy(fit.expression, sympy.symbols(names[:x.shape[1]]))
                table.append({"env": env, "seed": seed, "inputs": label, "seconds": round(seconds, 1),
                              "eval_nmse": nmse, "ctrl_slope": slope, "ctrl_r2": r2, "nodes": size(fit.expression),
                              "law": str(law.evalf(3))})
                print(f"  seed {seed} {label:7s} {seconds:6.1f} s  eval NMSE {nmse:.3g}  control cost held: slope "
                      f"{slope:.2f}, R2 {r2:.2f}  ({size(fit.expression)} nodes) {law.evalf(3)}", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    _common.append_rows(args.out, table, list(table[0]))


if __name__ == "__main__":
    main()
