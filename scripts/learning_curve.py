"""Learning curves on CartPole with the paper's Fig. 3 protocol: evaluate every 10 transitions.

For each model (symbolic, mlp) and seed: collect `--initial-random` random transitions, then repeat
{one PETS training round on the whole buffer; `--eval-episodes` evaluation episodes (not added to
the buffer); `--eval-every` more transitions collected by the planning agent (added)} until the
buffer holds `--max-transitions`. Components are MBRL-lib's: `create_one_dim_tr_model`,
`ModelTrainer` through `train_model_and_save_model_and_data`, `ModelEnv` and the CEM
`TrajectoryOptimizerAgent` from `create_trajectory_optim_agent_for_model`, all configured by the
plugin's config composed with `overrides=pets_cartpole dynamics_model=<model>`.
Rows (one per evaluation episode) are appended to `<out>/learning_curve.csv`; done (model, seed)
pairs are skipped.

    .venv/bin/python scripts/learning_curve.py --models symbolic mlp --seeds 0 1 2 --max-transitions 20
    .venv/bin/python scripts/learning_curve.py --plot-only
"""
import argparse
import pathlib
import time

import numpy as np
import torch

import mbrl.models
import mbrl.planning
import mbrl.util.common

import _common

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
    # Operon's evaluation budget pinned to 2e5 (the plugin's default when docs/results.md was
    # measured; it is 1e5 since), so resumed pieces all search alike.
    "++overrides.symbolic_max_evaluations=200000",
], help="extra Hydra overrides, e.g. overrides.trial_length=50 algorithm.num_particles=10")
parser.add_argument("--torch-threads", type=int, default=1)
parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("exp/learning_curve"))
parser.add_argument("--plot-only", action="store_true")
args = parser.parse_args()

FIELDS = ["model", "seed", "transitions", "episode", "episode_return", "episode_length", "train_s", "eval_s"]
csv_path = args.out / "learning_curve.csv"


def plot(csv_file: pathlib.Path, png: pathlib.Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = _common.read_rows(csv_file)
    fig, ax = plt.subplots(figsize=(5, 3.6), dpi=90)
    for model in sorted({r["model"] for r in rows}):
        steps = sorted({int(r["transitions"]) for r in rows if r["model"] == model})
        # Per seed: mean over its evaluation episodes; then median and min-max across seeds.
        per_seed = [[np.mean([float(r["episode_return"]) for r in rows if r["model"] == model
                              and int(r["transitions"]) == n and r["seed"] == s])
                     for s in sorted({r["seed"] for r in rows if r["model"] == model and int(r["transitions"]) == n})]
                    for n in steps]
        ax.plot(steps, [np.median(v) for v in per_seed], marker="o", label=f"{model} (median of seeds)")
        ax.fill_between(steps, [min(v) for v in per_seed], [max(v) for v in per_seed], alpha=0.2)
    ax.set(xlabel="collected transitions (random + agent)", ylabel="evaluation return",
           title="CartPole (band: min-max over seeds)", ylim=(0, 210))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png)
    # Median over seeds of each seed's mean evaluation return, and how many seeds scored 200 on
    # every evaluation episode.
    lines = ["| model | transitions | median return | min-max over seeds | seeds with all episodes at 200 |",
             "| --- | --- | --- | --- | --- |"]
    for model in sorted({r["model"] for r in rows}):
        for n in sorted({int(r["transitions"]) for r in rows if r["model"] == model}):
            sel = [r for r in rows if r["model"] == model and int(r["transitions"]) == n]
            seeds = sorted({r["seed"] for r in sel})
            means = [np.mean([float(r["episode_return"]) for r in sel if r["seed"] == s]) for s in seeds]
            solved = sum(all(float(r["episode_return"]) >= 200 for r in sel if r["seed"] == s) for s in seeds)
            lines.append(f"| {model} | {n} | {np.median(means):.1f} | {min(means):.1f}-{max(means):.1f} | "
                         f"{solved}/{len(seeds)} |")
    (png.parent / "learning_curve_summary.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"wrote {png}")


if args.plot_only:
    plot(csv_path, args.out / "learning_curve.png")
    raise SystemExit(0)
if args.initial_random < 1 or args.eval_every < 1 or args.max_transitions < args.initial_random:
    parser.error("need --initial-random >= 1, --eval-every >= 1 and --max-transitions >= --initial-random")

_common.set_threads(args.torch_threads)
args.out.mkdir(parents=True, exist_ok=True)
done = {(r["model"], int(r["seed"])) for r in _common.read_rows(csv_path)}
print(f"torch threads {torch.get_num_threads()}")

for model_name in args.models:
    for seed in args.seeds:
        if (model_name, seed) in done:
            continue
        cfg = _common.compose(["overrides=pets_cartpole", f"dynamics_model={model_name}", "device=cpu",
                               f"seed={seed}", *args.overrides])
        np.random.seed(seed)
        torch.manual_seed(seed)
        env, term_fn, reward_fn = _common.make_env(cfg)
        eval_env, *_ = _common.make_env(cfg)
        buffer = _common.new_buffer(cfg, env, args.max_transitions, seed)
        _common.collect_random(env, buffer, args.initial_random, seed)
        model = _common.build_model(cfg, env)
        trainer = _common.build_trainer(cfg, model)
        generator = torch.Generator(device=cfg.device)
        generator.manual_seed(seed)
        model_env = mbrl.models.ModelEnv(env, model, term_fn, reward_fn, generator=generator)
        agent = mbrl.planning.create_trajectory_optim_agent_for_model(
            model_env, cfg.algorithm.agent, num_particles=cfg.algorithm.num_particles)
        rows = []
        obs, done_episode = None, True
        while True:
            start = time.perf_counter()
            _common.train(cfg, model, trainer, buffer)
            train_s = time.perf_counter() - start
            for episode in range(args.eval_episodes):
                start = time.perf_counter()
                eval_obs, _ = eval_env.reset(seed=1000 * (seed + 1) + 10 * len(buffer) + episode)
                agent.reset()
                ret, length, end = 0.0, 0, False
                while not end:
                    eval_obs, reward, terminated, truncated, _ = eval_env.step(agent.act(eval_obs))
                    ret, length, end = ret + reward, length + 1, terminated or truncated
                row = {"model": model_name, "seed": seed, "transitions": len(buffer), "episode": episode,
                       "episode_return": ret, "episode_length": length, "train_s": round(train_s, 2),
                       "eval_s": round(time.perf_counter() - start, 2)}
                print(row, flush=True)
                rows.append(row)
            if len(buffer) >= args.max_transitions:
                break
            # The agent collects the next transitions in its own (training) episode, which
            # continues across evaluations and restarts when it ends.
            for _ in range(min(args.eval_every, args.max_transitions - len(buffer))):
                if done_episode:
                    obs, _ = env.reset()
                    agent.reset()
                obs, _, terminated, truncated, _ = mbrl.util.common.step_env_and_add_to_buffer(
                    env, obs, agent, {}, buffer)
                done_episode = terminated or truncated
        _common.append_rows(csv_path, rows, FIELDS)
plot(csv_path, args.out / "learning_curve.png")
