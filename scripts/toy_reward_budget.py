"""Which Operon budget recovers the toy MDP's reward law from 500 random transitions, and how fast?

Fits one SymbolicEnsemble member (the plugin's own standardise-fit-fold path) on 500 random-policy
transitions of the real toy env, for several Operon budgets and seeds, and prints the reward's
normalised MSE on the training rows and on an extrapolation grid s in [-6, 6] (a = 0), with the wall
time of the fit. Results: CSV in --out. Run: `.venv/bin/python scripts/toy_reward_budget.py`.
"""
import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np
import torch

from mbrl_symbolic import SymbolicEnsemble
from mbrl_symbolic.envs import Toy1DEnv
from mbrl_symbolic.envs.toy_1d import toy_1d_reward

parser = argparse.ArgumentParser(description=__doc__)
parser.add_argument("--transitions", type=int, default=500)
parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
parser.add_argument("--budgets", type=str, default="", help="JSON list of budget dicts (defaults below)")
parser.add_argument("--n-threads", type=int, default=2)
parser.add_argument("--out", type=Path, default=Path("exp/toy_reward_budget"))
args = parser.parse_args()

TOY_SYMBOLS = "add,sub,mul,div,constant,variable,sin,exp,abs"
BUDGETS = json.loads(args.budgets) if args.budgets else [
    {"population_size": 1000, "max_evaluations": 200000, "optimizer_iterations": 5, "max_length": 40},
    {"population_size": 1000, "max_evaluations": 1000000, "optimizer_iterations": 5, "max_length": 40},
    {"population_size": 2000, "max_evaluations": 1000000, "optimizer_iterations": 5, "max_length": 30},
    {"population_size": 1000, "max_evaluations": 1000000, "optimizer_iterations": 10, "max_length": 25,
     "allowed_symbols": "add,mul,constant,variable,sin,exp,abs"},
]
torch.set_num_threads(1)
print(f"torch threads 1, Operon n_threads {args.n_threads}")


def random_transitions(n: int, seed: int):
    env, rng = Toy1DEnv(), np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    rows = []
    for _ in range(n):
        act = rng.uniform(-1, 1, size=1)
        nxt, rew, _, trunc, _ = env.step(act)
        rows.append((obs[0], act[0], nxt[0] - obs[0], rew))
        obs = env.reset()[0] if trunc else nxt
    return np.array(rows, dtype=np.float64)


args.out.mkdir(parents=True, exist_ok=True)
grid = np.linspace(-6, 6, 2001)
grid_in = torch.tensor(np.stack([grid, np.zeros_like(grid)], axis=1))
true_grid = toy_1d_reward(grid)
rows_out = []
for b, budget in enumerate(BUDGETS):
    for seed in args.seeds:
        data = random_transitions(args.transitions, seed)
        regressor = {"_target_": "pyoperon.sklearn.SymbolicRegressor", "allowed_symbols": TOY_SYMBOLS,
                     "generations": 10000, "max_time": 600, "objectives": ["r2"], "n_threads": args.n_threads,
                     **budget}
        model = SymbolicEnsemble(2, 2, "cpu", regressor, ensemble_size=1, propagation_method=None, seed=seed)
        x, y = torch.tensor(data[:, :2]), torch.tensor(data[:, 2:])
        model.update(x[None], target=y[None])
        start = time.perf_counter()
        with torch.no_grad():
            train_pred = model.forward(x)[0][0, :, 1].numpy()
            wall = time.perf_counter() - start
            grid_pred = model.forward(grid_in)[0][0, :, 1].numpy()
        nmse_train = float(np.mean((train_pred - data[:, 3]) ** 2) / np.var(data[:, 3]))
        nmse_grid = float(np.mean((grid_pred - true_grid) ** 2) / np.var(true_grid))
        row = {"budget": b, **budget, "seed": seed, "fit_s": round(wall, 1),
               "nmse_train": nmse_train, "nmse_extrapolation": nmse_grid,
               "reward_eq": str(model.equations(member=0, digits=3)[-1].rhs)}
        print(row, flush=True)
        rows_out.append(row)
fields = sorted({k for r in rows_out for k in r}, key=lambda k: list(rows_out[-1]).index(k) if k in rows_out[-1] else 99)
with open(args.out / "budgets.csv", "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=fields)
    w.writeheader()
    w.writerows(rows_out)
