"""The paper's toy 1-D MDP (Figs. 2 and 4): one model update from random transitions, then roll-outs.

For each model (symbolic, mlp), number of random transitions (500 and 20) and seed: collect the
random-policy transitions of `toy_1d`, run one PETS training round (MBRL-lib's trainer through
`train_model_and_save_model_and_data`, config composed with `overrides=pets_toy_1d
dynamics_model=<model>`), then run `--eval-episodes` evaluation episodes with MBRL-lib's CEM agent
on that model (learned reward; the paper's CEM settings from pets_toy_1d). Each return is divided by
the exact optimal return from the same start state, computed by dynamic programming on a grid of
step `--grid-step` (the optimum of `s' = s + a`, `|a| <= 1`, is a max over a window, so the grid
value is exact up to the grid step). Writes `<out>/toy_mdp.csv` (one row per episode), per-run JSON
with the members' learned reward at a = 0 and the roll-outs, and `<out>/toy_mdp.png`.

    .venv/bin/python scripts/toy_mdp.py --models symbolic mlp --random-transitions 500 20 --seeds 0 1 2
    .venv/bin/python scripts/toy_mdp.py --plot-only
"""
import argparse
import json
import pathlib

import numpy as np
import scipy.ndimage
import torch

import _common
from mbrl_symbolic.envs.toy_1d import toy_1d_reward

FIELDS = ["model", "random_transitions", "seed", "episode", "start_state", "episode_return",
          "optimal_return", "fraction_of_optimal", "reward_nmse_extrapolation", "train_s"]
S_PLOT = np.linspace(-11, 11, 1101)


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--models", nargs="+", default=["symbolic", "mlp"])
    parser.add_argument("--random-transitions", type=int, nargs="+", default=[500, 20])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--eval-episodes", type=int, default=3)
    parser.add_argument("--overrides", nargs="*", default=[], help="extra Hydra overrides for every run")
    parser.add_argument("--grid-step", type=float, default=1e-3, help="dynamic-programming grid step")
    parser.add_argument("--torch-threads", type=int, default=1)
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("exp/toy_mdp"))
    parser.add_argument("--plot-only", action="store_true")
    return parser.parse_args()


class OptimalReturn:
    """Exact optimal return of the toy MDP by dynamic programming on a grid of step ``h``.

    ``V_k(s) = max_{|s' - s| <= 1} r(s') + V_{k-1}(s')``; the max over the window is a sliding
    maximum over the grid, so ``V_k`` costs one pass per step."""

    def __init__(self, horizon: int, h: float, reach: float):
        self.h = h
        self.grid = np.arange(-round(reach / h), round(reach / h) + 1) * h
        self.window = round(1.0 / h)
        r = toy_1d_reward(self.grid)
        self.q = r.copy()  # r(s') + V_{k-1}(s') for the last step k = horizon
        for _ in range(horizon - 1):
            v = scipy.ndimage.maximum_filter1d(self.q, 2 * self.window + 1, mode="constant", cval=-np.inf)
            self.q = r + v

    def __call__(self, s0: float) -> float:
        i = int(np.searchsorted(self.grid, s0))
        lo, hi = np.searchsorted(self.grid, [s0 - 1.0, s0 + 1.0 + 1e-12])
        if lo == 0 or hi >= len(self.grid) or i >= len(self.grid):
            raise ValueError(f"start state {s0} lies outside the DP grid; enlarge its reach.")
        return float(self.q[lo:hi].max())


def run(args: argparse.Namespace, model_name: str, n: int, seed: int) -> list:
    """One model update from ``n`` random transitions, then the evaluation episodes; writes the
    members' learned reward at a = 0 and the roll-outs to ``curves/``."""
    cfg = _common.compose([f"dynamics_model={model_name}", "overrides=pets_toy_1d", "device=cpu", f"seed={seed}",
                           *args.overrides])
    optimal = OptimalReturn(cfg.overrides.trial_length, args.grid_step, reach=cfg.overrides.trial_length + 2)
    np.random.seed(seed)
    torch.manual_seed(seed)
    env, term_fn, reward_fn, buffer = _common.random_data(cfg, n, seed)
    model = _common.build_model(cfg, env)
    train_s = _common.train_round(cfg, model, _common.build_trainer(cfg, model), buffer)
    _, agent = _common.build_agent(cfg, env, model, term_fn, reward_fn)
    # Each member's learned reward at a = 0 (the paper's top row), through the wrapper's own input
    # processing, so the MLP sees normalised inputs and the symbolic model raw ones; the best
    # elite's normalised MSE against the true law on s in [-6, 6] measures extrapolation.
    with torch.no_grad():
        grid = torch.tensor(S_PLOT[:, None], dtype=torch.float32)
        member_out = model.model.forward(model._get_model_input(grid, torch.zeros_like(grid)),
                                         use_propagation=False)[0]
    inside = np.abs(S_PLOT) <= 6
    best = member_out[model.model.elite_models[0], :, -1].double().numpy()[inside]
    true = toy_1d_reward(S_PLOT[inside])
    extrapolation = float(np.mean((best - true) ** 2) / np.var(true))
    rows, episodes = [], []
    for episode in range(args.eval_episodes):
        states, rewards = _common.run_episode(env, agent, seed=10_000 + 100 * seed + episode)
        best_return = optimal(states[0])
        episodes.append({"states": states, "rewards": rewards, "return": sum(rewards), "optimal": best_return})
        rows.append({"model": model_name, "random_transitions": n, "seed": seed, "episode": episode,
                     "start_state": states[0], "episode_return": sum(rewards), "optimal_return": best_return,
                     "fraction_of_optimal": sum(rewards) / best_return, "reward_nmse_extrapolation": extrapolation,
                     "train_s": round(train_s, 2)})
        print(rows[-1], flush=True)
    data = buffer.get_all()
    (args.out / "curves" / f"{model_name}_{n}_seed{seed}.json").write_text(json.dumps({
        "model": model_name, "random_transitions": n, "seed": seed,
        "elites": [int(e) for e in model.model.elite_models],
        "member_reward": member_out[..., -1].double().cpu().numpy().round(4).tolist(),
        "train_next_s": data.next_obs[:, 0].round(4).tolist(), "train_r": data.rewards.round(4).tolist(),
        "episodes": episodes,
    }))
    return rows


def plot(out: pathlib.Path, png: pathlib.Path, seed: int) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    runs = sorted(out.glob(f"curves/*_seed{seed}.json"), key=lambda p: (-json.loads(p.read_text())["random_transitions"], p.name))
    if not runs:
        print("no runs to plot")
        return
    fig, axes = plt.subplots(2, len(runs), figsize=(3.2 * len(runs), 5.2), dpi=55, squeeze=False)
    true_r = toy_1d_reward(S_PLOT)
    for col, path in enumerate(runs):
        run = json.loads(path.read_text())
        top, bottom = axes[0, col], axes[1, col]
        top.plot(S_PLOT, true_r, color="k", lw=2, label="true")
        for m, curve in enumerate(run["member_reward"]):
            elite = m in run["elites"]
            top.plot(S_PLOT, curve, lw=1.2 if elite else 0.6, ls="-" if elite else ":",
                     label="elites" if elite and m == min(run["elites"]) else None)
        top.scatter(run["train_next_s"], run["train_r"], s=4, color="tab:red", zorder=3, label="data")
        top.set(title=f"{run['model']}, {run['random_transitions']} random", ylim=(-45, 45), xlabel="s (a = 0)")
        bottom.plot(S_PLOT, true_r, color="0.7")
        for ep in run["episodes"]:
            bottom.plot(ep["states"][1:], ep["rewards"], marker="o", ms=3,
                        label=f"{ep['return']:.0f} / {ep['optimal']:.0f}")
        bottom.set(ylim=(-45, 45), xlabel="s visited (return / optimal)")
        top.legend(fontsize=6)
        bottom.legend(fontsize=6)
    axes[0, 0].set_ylabel("reward")
    axes[1, 0].set_ylabel("true reward")
    fig.tight_layout()
    fig.savefig(png)
    print(f"wrote {png}")


def summarise(csv_file: pathlib.Path, md: pathlib.Path) -> None:
    """Fraction of the optimal return per model and data size, over all evaluation episodes."""
    rows = _common.read_rows(csv_file)
    table = []
    for model in sorted({r["model"] for r in rows}):
        for n in sorted({int(r["random_transitions"]) for r in rows if r["model"] == model}, reverse=True):
            sel = [r for r in rows if r["model"] == model and int(r["random_transitions"]) == n]
            per_seed = {r["seed"]: r.get("reward_nmse_extrapolation") for r in sel}
            nmse = [float(v) for v in per_seed.values() if v not in (None, "")]
            table.append([model, n, len(per_seed),
                          _common.median_range([float(r["fraction_of_optimal"]) for r in sel], "{:.3f}"),
                          _common.median_range(nmse, "{:.1e}")])
    text = _common.markdown_table(["model", "random transitions", "seeds",
                                   "fraction of optimal: median [min, max] over episodes",
                                   "reward NMSE on s in [-6, 6], a = 0 (best elite, per seed)"], table)
    md.write_text(text)
    print(text)


def main() -> None:
    args = parse_args()
    csv_path = args.out / "toy_mdp.csv"
    if not args.plot_only:
        torch.set_num_threads(args.torch_threads)
        print(f"torch threads {torch.get_num_threads()}")
        (args.out / "curves").mkdir(parents=True, exist_ok=True)
        done = {(r["model"], int(r["random_transitions"]), int(r["seed"])) for r in _common.read_rows(csv_path)}
        for model_name in args.models:
            for n in args.random_transitions:
                for seed in args.seeds:
                    if (model_name, n, seed) not in done:
                        _common.append_rows(csv_path, run(args, model_name, n, seed), FIELDS)
    plot(args.out, args.out / "toy_mdp.png", seed=0)
    summarise(csv_path, args.out / "toy_mdp_summary.md")


if __name__ == "__main__":
    main()
