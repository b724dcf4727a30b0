"""Learning curves on CartPole with the paper's Fig. 3 protocol: evaluate every 10 transitions.

For each model (symbolic, mlp) and seed: collect `--initial-random` random transitions, then repeat
{one PETS training round on the whole buffer; `--eval-episodes` evaluation episodes (not added to
the buffer); `--eval-every` more transitions collected by the planning agent (added)} until the
buffer holds `--max-transitions`. Models, trainer, `ModelEnv` and the CEM agent are MBRL-lib's,
configured by the plugin's config composed with `overrides=pets_cartpole dynamics_model=<model>`.
Rows (one per evaluation episode) are appended to `<out>/learning_curve.csv`; done (model, seed)
pairs are skipped.

    .venv/bin/python scripts/learning_curve.py --models symbolic mlp --seeds 0 1 2 --max-transitions 20
    .venv/bin/python scripts/learning_curve.py --plot-only
"""
import argparse
import pathlib
import time
from typing import List

import numpy as np
import torch

import mbrl.util.common

import _common

FIELDS = ["model", "seed", "transitions", "episode", "episode_return", "episode_length", "train_s", "eval_s"]


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--models", nargs="+", default=["symbolic", "mlp"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--initial-random", type=int, default=10, help="random transitions before the first update")
    parser.add_argument("--eval-every", type=int, default=10, help="agent transitions between evaluations")
    parser.add_argument("--max-transitions", type=int, default=20, help="collected transitions in total")
    parser.add_argument("--eval-episodes", type=int, default=3)
    parser.add_argument("--overrides", nargs="*", default=[
        # The paper's MLP training (up to 2000 epochs, patience 25); symbolic fits once per round.
        "overrides.num_epochs_train_model=2000", "overrides.patience=25",
    ], help="extra Hydra overrides, e.g. overrides.trial_length=50 algorithm.num_particles=10")
    parser.add_argument("--torch-threads", type=int, default=1)
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("exp/learning_curve"))
    parser.add_argument("--plot-only", action="store_true")
    args = parser.parse_args()
    if args.initial_random < 1 or args.eval_every < 1 or args.max_transitions < args.initial_random:
        parser.error("need --initial-random >= 1, --eval-every >= 1 and --max-transitions >= --initial-random")
    return args


def curve(args: argparse.Namespace, model_name: str, seed: int) -> List[dict]:
    """One model's learning curve for one seed: a row per evaluation episode."""
    cfg = _common.compose(["overrides=pets_cartpole", f"dynamics_model={model_name}", "device=cpu", f"seed={seed}",
                           *args.overrides])
    np.random.seed(seed)
    torch.manual_seed(seed)
    env, term_fn, reward_fn, buffer = _common.random_data(cfg, args.initial_random, seed,
                                                          capacity=args.max_transitions)
    eval_env, *_ = _common.make_env(cfg)
    model = _common.build_model(cfg, env)
    trainer = _common.build_trainer(cfg, model)
    _, agent = _common.build_agent(cfg, env, model, term_fn, reward_fn)
    rows, obs, episode_over = [], None, True
    while True:
        train_s = _common.train_round(cfg, model, trainer, buffer)
        for episode in range(args.eval_episodes):
            start = time.perf_counter()
            _, rewards = _common.run_episode(eval_env, agent, seed=1000 * (seed + 1) + 10 * len(buffer) + episode)
            rows.append({"model": model_name, "seed": seed, "transitions": len(buffer), "episode": episode,
                         "episode_return": sum(rewards), "episode_length": len(rewards),
                         "train_s": round(train_s, 2), "eval_s": round(time.perf_counter() - start, 2)})
            print(rows[-1], flush=True)
        if len(buffer) >= args.max_transitions:
            return rows
        # The agent collects the next transitions in its own (training) episode, which continues
        # across evaluations and restarts when it ends.
        for _ in range(min(args.eval_every, args.max_transitions - len(buffer))):
            if episode_over:
                obs, _ = env.reset()
                agent.reset()
            obs, _, terminated, truncated, _ = mbrl.util.common.step_env_and_add_to_buffer(env, obs, agent, {}, buffer)
            episode_over = terminated or truncated


def report(csv_file: pathlib.Path, out: pathlib.Path) -> None:
    """Per model and data size: each seed's mean evaluation return, then median [min, max] over
    seeds, and how many seeds scored 200 in every evaluation episode."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = _common.read_rows(csv_file)

    def per_seed(model, n):
        sel = [r for r in rows if r["model"] == model and int(r["transitions"]) == n]
        seeds = sorted({r["seed"] for r in sel})
        returns = [[float(r["episode_return"]) for r in sel if r["seed"] == s] for s in seeds]
        return [float(np.mean(v)) for v in returns], sum(min(v) >= 200 for v in returns)

    fig, ax = plt.subplots(figsize=(5, 3.6), dpi=90)
    table = []
    for model in sorted({r["model"] for r in rows}):
        steps = sorted({int(r["transitions"]) for r in rows if r["model"] == model})
        means = [per_seed(model, n)[0] for n in steps]
        ax.plot(steps, [np.median(v) for v in means], marker="o", label=f"{model} (median of seeds)")
        ax.fill_between(steps, [min(v) for v in means], [max(v) for v in means], alpha=0.2)
        for n, v in zip(steps, means):
            table.append([model, n, _common.median_range(v, "{:.1f}"), f"{per_seed(model, n)[1]}/{len(v)}"])
    ax.set(xlabel="collected transitions (random + agent)", ylabel="evaluation return",
           title="CartPole (band: min-max over seeds)", ylim=(0, 210))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "learning_curve.png")
    text = _common.markdown_table(["model", "transitions", "return: median [min, max] over seeds",
                                   "seeds with all episodes at 200"], table)
    (out / "learning_curve_summary.md").write_text(text)
    print(text + f"wrote {out / 'learning_curve.png'}")


def main() -> None:
    args = parse_args()
    csv_path = args.out / "learning_curve.csv"
    if not args.plot_only:
        torch.set_num_threads(args.torch_threads)
        print(f"torch threads {torch.get_num_threads()}")
        args.out.mkdir(parents=True, exist_ok=True)
        done = {(r["model"], int(r["seed"])) for r in _common.read_rows(csv_path)}
        for model_name in args.models:
            for seed in args.seeds:
                if (model_name, seed) not in done:
                    _common.append_rows(csv_path, curve(args, model_name, seed), FIELDS)
    report(csv_path, args.out)


if __name__ == "__main__":
    main()
