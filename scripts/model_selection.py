"""Which rule should choose each member's expression from its search's Pareto front?

For each training size, seed and noise level: collect random-policy CartPole transitions (with
Gaussian noise of `noise` x each target's standard deviation added to the next states, if any),
run one PETS training round of the symbolic model (its Operon fronts are kept in the model), then
apply every selection rule to the same fronts: `one_se` (the smallest candidate within one
standard error of the lowest out-of-bag error), `best` (lowest out-of-bag error), `bic` and `mdl`
(Operon's criteria on the training rows). Each chosen expression is scored on clean held-out
transitions. Writes `<out>/model_selection.csv` (one row per rule, member and output) and prints
the median size and held-out NMSE per rule, size, noise and output.

    .venv/bin/python scripts/model_selection.py --sizes 20 200 1000 --seeds 0 1 2 --noise 0 0.01
"""
import argparse
import pathlib

import numpy as np
import torch

import _common
from mbrl_symbolic.equations import size
from mbrl_symbolic.evaluation import compile_expression
from mbrl_symbolic.regressors import SELECTION_RULES, select_from_front

OUTPUTS = ["x", "x_dot", "theta", "theta_dot"]
FIELDS = ["size_n", "seed", "noise", "rule", "member", "output", "nodes", "heldout_nmse"]


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[20, 200, 1000])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--noise", type=float, nargs="+", default=[0.0, 0.01],
                        help="noise standard deviation, relative to each target's standard deviation")
    parser.add_argument("--n-test", type=int, default=5000)
    parser.add_argument("--overrides", nargs="*", default=[], help="extra Hydra overrides")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("exp/model_selection"))
    return parser.parse_args()


def rows_for(args, n: int, seed: int, noise: float, test) -> list:
    cfg = _common.compose(["overrides=pets_cartpole", "dynamics_model=symbolic", "device=cpu", f"seed={seed}",
                           *args.overrides])
    env, _, _, buffer = _common.random_data(cfg, n, seed)
    if noise:
        rng = np.random.default_rng(10_000 + seed)
        delta = buffer.next_obs[:n] - buffer.obs[:n]
        buffer.next_obs[:n] += noise * delta.std(axis=0) * rng.standard_normal(delta.shape)
    model = _common.build_model(cfg, env)
    _common.train_round(cfg, model, _common.build_trainer(cfg, model), buffer)
    x = torch.tensor(np.concatenate([test.obs, test.act], axis=1), dtype=torch.float64)
    target = test.next_obs - test.obs
    rows = []
    for m, outputs in enumerate(model.model.fronts):
        for o, front in enumerate(outputs):
            for rule in SELECTION_RULES:
                expr = front[select_from_front(front, rule)].expression
                with torch.no_grad():
                    pred = compile_expression(expr, 0)(x, torch.tensor(expr.constants, dtype=torch.float64)).numpy()
                nmse = float(np.mean((pred - target[:, o]) ** 2) / target[:, o].var())
                rows.append({"size_n": n, "seed": seed, "noise": noise, "rule": rule, "member": m,
                             "output": OUTPUTS[o], "nodes": size(expr), "heldout_nmse": nmse})
    return rows


def main() -> None:
    args = parse_args()
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    csv_path = args.out / "model_selection.csv"
    done = {(int(r["size_n"]), int(r["seed"]), float(r["noise"])) for r in _common.read_rows(csv_path)}
    cfg = _common.compose(["overrides=pets_cartpole", "device=cpu"])
    test = _common.random_data(cfg, args.n_test, 1000)[3].get_all()
    for n in args.sizes:
        for seed in args.seeds:
            for noise in args.noise:
                if (n, seed, noise) not in done:
                    _common.append_rows(csv_path, rows_for(args, n, seed, noise, test), FIELDS)
                    print(f"done n={n} seed={seed} noise={noise}", flush=True)
    rows = [r for r in _common.read_rows(csv_path) if r["output"] in ("x_dot", "theta_dot")]
    table = []
    for n in sorted({int(r["size_n"]) for r in rows}):
        for noise in sorted({float(r["noise"]) for r in rows}):
            for output in ("x_dot", "theta_dot"):
                sel = [r for r in rows if int(r["size_n"]) == n and float(r["noise"]) == noise and r["output"] == output]
                cells = []
                for rule in SELECTION_RULES:
                    mine = [r for r in sel if r["rule"] == rule]
                    cells.append(f"{np.median([int(r['nodes']) for r in mine]):.0f} nodes, "
                                 f"{np.median([float(r['heldout_nmse']) for r in mine]):.1e}")
                table.append([n, noise, output, *cells])
    text = _common.markdown_table(["transitions", "noise", "output", *SELECTION_RULES], table)
    (args.out / "model_selection_summary.md").write_text(text)
    print("median over seeds and members: sympy nodes, held-out NMSE\n" + text)


if __name__ == "__main__":
    main()
