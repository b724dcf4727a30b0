"""Which Operon budget recovers the toy MDP's reward law from random transitions, and how fast?

For each budget and seed: collect `--transitions` random-policy transitions of `toy_1d` (as PETS
does), fit the reward with the plugin's own fitting step (`mbrl_symbolic.fitting.fit_output`:
standardise, search, fold back) on all of them, and report the reward's normalised MSE on the
training rows and on an extrapolation grid s in [-6, 6] (a = 0), with the fit's wall time.
Results: `<out>/budgets.csv`.

    .venv/bin/python scripts/toy_reward_budget.py
"""
import argparse
import csv
import json
import pathlib
import time

import numpy as np
import omegaconf
import sympy
import torch

import _common
from mbrl_symbolic.algebra import to_sympy
from mbrl_symbolic.evaluation import compile_expression
from mbrl_symbolic.envs.toy_1d import toy_1d_reward
from mbrl_symbolic.fitting import FitSettings, fit_output

TOY_SYMBOLS = "add,sub,mul,div,constant,variable,sin,exp,abs"
BUDGETS = [
    {"population_size": 1000, "max_evaluations": 200000, "optimizer_iterations": 5, "max_length": 40},
    {"population_size": 1000, "max_evaluations": 1000000, "optimizer_iterations": 5, "max_length": 40},
    {"population_size": 2000, "max_evaluations": 1000000, "optimizer_iterations": 5, "max_length": 30},
    {"population_size": 1000, "max_evaluations": 1000000, "optimizer_iterations": 10, "max_length": 25,
     "allowed_symbols": "add,mul,constant,variable,sin,exp,abs"},
]


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--transitions", type=int, default=500)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--budgets", type=json.loads, default=BUDGETS, help="JSON list of Operon budget dicts")
    parser.add_argument("--n-threads", type=int, default=2, help="Operon threads per fit")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("exp/toy_reward_budget"))
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    torch.set_num_threads(1)
    print(f"torch threads 1, Operon n_threads {args.n_threads}")
    cfg = _common.compose(["overrides=pets_toy_1d", "device=cpu"])
    grid = np.stack([np.linspace(-6, 6, 2001), np.zeros(2001)], axis=1)
    rows = []
    for b, budget in enumerate(args.budgets):
        for seed in args.seeds:
            _, _, _, buffer = _common.random_data(cfg, args.transitions, seed)
            data = buffer.get_all()
            x = np.concatenate([data.obs, data.act], axis=1).astype(np.float64)
            regressor = omegaconf.OmegaConf.create({
                "_target_": "mbrl_symbolic.regressors.OperonRegressor", "allowed_symbols": TOY_SYMBOLS,
                "generations": 10000, "max_time": 600, "objectives": ["r2"], "n_threads": args.n_threads, **budget})
            start = time.perf_counter()
            expr = fit_output(x, data.rewards.astype(np.float64), FitSettings(regressor), random_state=seed).expression
            wall = time.perf_counter() - start
            law = compile_expression(expr, 0)
            constants = torch.tensor(expr.constants, dtype=torch.float64)
            with torch.no_grad():
                train_pred = law(torch.tensor(x), constants).numpy()
                grid_pred = law(torch.tensor(grid), constants).numpy()
            true_grid = toy_1d_reward(grid[:, 0])
            rows.append({"budget": b, **budget, "seed": seed, "fit_s": round(wall, 1),
                         "nmse_train": float(np.mean((train_pred - data.rewards) ** 2) / np.var(data.rewards)),
                         "nmse_extrapolation": float(np.mean((grid_pred - true_grid) ** 2) / np.var(true_grid)),
                         "reward_eq": str(to_sympy(expr, sympy.symbols("s a")).evalf(3))})
            print(rows[-1], flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with open(args.out / "budgets.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)


if __name__ == "__main__":
    main()
