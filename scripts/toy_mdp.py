"""The paper's toy 1-D MDP (Figs. 2 and 4): one model update from random transitions, then roll-outs.

One job per model (`dynamics_model`: symbolic, mlp), number of random transitions (`measure.size`,
the paper's 500 and 20) and seed: collect the random-policy transitions of `toy_1d`, run one PETS
training round (MBRL-lib's trainer through `train_model_and_save_model_and_data`, the plugin's
config with `overrides=pets_toy_1d`), then run `measure.eval_episodes` evaluation episodes with
MBRL-lib's CEM agent on that model (learned reward; the paper's CEM settings from pets_toy_1d).
Each return is divided by the exact optimal return from the same start state, computed by dynamic
programming on a grid of step `measure.grid_step` (the optimum of `s' = s + a`, `|a| <= 1`, is a
max over a window, so the grid value is exact up to the grid step). A job's rows: one per episode;
it also writes `curves/<model>_<size>_seed<seed>.json` under `measure.out` with the members'
learned reward at a = 0 and the roll-outs, which `toy_mdp.png` plots for seed 0.

The run of docs/notes/results_log.md section 4:

    .venv/bin/python scripts/toy_mdp.py -m dynamics_model=symbolic measure.size=500,100,50,20 \
        seed=0,1,2 [hydra/launcher=local]

Settings: scripts/conf/toy_mdp.yaml (`measure.*`, and any mbrl-symbolic key); rows, curves and the
summary (`toy_mdp_summary.md`, `toy_mdp.png`) go to `measure.out` (exp/toy_mdp), and a rerun skips
the points already measured (scripts/_sweep.py; `scripts/aggregate.py measure.script=toy_mdp
measure.folders=exp/toy_mdp` rewrites the summary alone).
"""
import json
import pathlib
from typing import Dict, List

import numpy as np
import omegaconf
import torch

import _common
import _sweep
from mbrl_symbolic.envs.toy_1d import Toy1DOptimalReturn, toy_1d_reward

S_PLOT = np.linspace(-11, 11, 1101)
PLOT_SEED = 0  # the seed whose runs toy_mdp.png shows


def measure(cfg: omegaconf.DictConfig) -> List[dict]:
    """One model update from ``measure.size`` random transitions, then the evaluation episodes;
    writes the members' learned reward at a = 0 and the roll-outs to ``curves/``."""
    m, seed, n = cfg.measure, cfg.seed, int(cfg.measure.size)
    model_name = _sweep.choice("dynamics_model")
    optimal = Toy1DOptimalReturn(cfg.overrides.trial_length, m.grid_step)
    np.random.seed(seed)
    torch.manual_seed(seed)
    env, term_fn, reward_fn, buffer = _common.random_data(cfg, n, seed)
    model = _common.build_model(cfg, env)
    train_s = _common.train_round(cfg, model, _common.build_trainer(cfg, model), buffer)
    _, agent = _common.build_agent(cfg, env, model, term_fn, reward_fn)
    # Each member's learned reward at a = 0 (the paper's top row), through the wrapper's own input
    # processing, so the MLP sees normalised inputs and the symbolic model raw ones; the best
    # elite's normalised MSE against the true law on s in [-6, 6] measures extrapolation.
    grid = S_PLOT[:, None].astype(np.float32)
    with torch.no_grad():
        member_out = model.model.forward(_common.model_inputs(model, grid, np.zeros_like(grid)),
                                         use_propagation=False)[0]
    inside = np.abs(S_PLOT) <= 6
    best = member_out[model.model.elite_models[0], :, -1].double().numpy()[inside]
    true = toy_1d_reward(S_PLOT[inside])
    extrapolation = float(np.mean((best - true) ** 2) / np.var(true))
    rows, episodes = [], []
    for episode in range(m.eval_episodes):
        states, rewards, _ = _common.run_episode(env, agent, seed=10_000 + 100 * seed + episode)
        best_return = optimal(states[0])
        episodes.append({"states": states, "rewards": rewards, "return": sum(rewards), "optimal": best_return})
        rows.append({"model": model_name, "random_transitions": n, "seed": int(seed), "episode": episode,
                     "start_state": states[0], "episode_return": sum(rewards), "optimal_return": best_return,
                     "fraction_of_optimal": sum(rewards) / best_return, "reward_nmse_extrapolation": extrapolation,
                     "train_s": round(train_s, 2)})
    data = buffer.get_all()
    _sweep.write_atomically(_sweep.out_dir(cfg) / "curves" / f"{model_name}_{n}_seed{seed}.json", json.dumps({
        "model": model_name, "random_transitions": n, "seed": int(seed),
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
    runs = sorted(out.glob(f"curves/*_seed{seed}.json"),
                  key=lambda p: (-json.loads(p.read_text())["random_transitions"], p.name))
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
    plt.close(fig)
    print(f"wrote {png}")


def summarise(rows: List[Dict], out: pathlib.Path) -> None:
    """``toy_mdp.png`` (seed 0's runs) and ``toy_mdp_summary.md``: the fraction of the optimal
    return per model and data size, over all evaluation episodes."""
    plot(out, out / "toy_mdp.png", seed=PLOT_SEED)
    table = []
    for model in sorted({r["model"] for r in rows}):
        for n in sorted({int(r["random_transitions"]) for r in _sweep.cells(rows, model=model)}, reverse=True):
            sel = _sweep.cells(rows, model=model, random_transitions=n)
            per_seed = {r["seed"]: r.get("reward_nmse_extrapolation") for r in sel}
            nmse = [float(v) for v in per_seed.values() if v is not None]
            table.append([model, n, len(per_seed),
                          _common.median_range([float(r["fraction_of_optimal"]) for r in sel], "{:.3f}"),
                          _common.median_range(nmse, "{:.1e}")])
    text = _common.markdown_table(["model", "random transitions", "seeds",
                                   "fraction of optimal: median [min, max] over episodes",
                                   "reward NMSE on s in [-6, 6], a = 0 (best elite, per seed)"], table)
    (out / "toy_mdp_summary.md").write_text(text)
    print(text)


if __name__ == "__main__":
    _sweep.main("toy_mdp", measure)
