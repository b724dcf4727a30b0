"""Learning curves on CartPole with the paper's Fig. 3 protocol: evaluate every 10 transitions.

One job per model (`dynamics_model`: symbolic, mlp) and seed: collect `measure.initial_random`
random transitions, then repeat {one PETS training round on the whole buffer;
`measure.eval_episodes` evaluation episodes (not added to the buffer); `measure.eval_every` more
transitions collected by the planning agent (added)} until the buffer holds
`measure.max_transitions`. Models, trainer, `ModelEnv` and the CEM agent are MBRL-lib's, configured
by the plugin's config with `overrides=pets_cartpole` and the job's `dynamics_model`. A job's rows:
one per evaluation episode.

The run of docs/benchmarks/classic_control.md (the shipped defaults; one Operon thread per search,
since another run shared the second core):

    .venv/bin/python scripts/learning_curve.py -m dynamics_model=symbolic seed=0,1,2 dynamics_model.regressor.n_threads=1
    .venv/bin/python scripts/learning_curve.py -m dynamics_model=mlp seed=0   # its planning: 4-5 s per step here

Settings: scripts/conf/learning_curve.yaml (`measure.*`, the paper's MLP training under
`overrides:`, and any mbrl-symbolic key); rows and the summary (`learning_curve_summary.md`,
`learning_curve.png`) go to `measure.out` (exp/learning_curve), and a rerun skips the points
already measured (scripts/_sweep.py; `scripts/aggregate.py measure.script=learning_curve
measure.folders=exp/learning_curve` rewrites the summary alone).
"""
import logging
import pathlib
import time
from typing import Dict, List

import numpy as np
import omegaconf
import torch

import mbrl.util.common

import _common
import _sweep
from mbrl_symbolic.envs import make_env

log = logging.getLogger(__name__)


def measure(cfg: omegaconf.DictConfig) -> List[dict]:
    """One model's learning curve for one seed: a row per evaluation episode."""
    m, seed = cfg.measure, cfg.seed
    if m.initial_random < 1 or m.eval_every < 1 or m.max_transitions < m.initial_random:
        raise SystemExit("need measure.initial_random >= 1, measure.eval_every >= 1 and "
                         "measure.max_transitions >= measure.initial_random")
    model_name = _sweep.choice("dynamics_model")
    np.random.seed(seed)
    torch.manual_seed(seed)
    env, term_fn, reward_fn, buffer = _common.random_data(cfg, m.initial_random, seed, capacity=m.max_transitions)
    eval_env, *_ = make_env(cfg)
    model = _common.build_model(cfg, env)
    trainer = _common.build_trainer(cfg, model)
    _, agent = _common.build_agent(cfg, env, model, term_fn, reward_fn)
    rows, obs, episode_over = [], None, True
    while True:
        train_s = _common.train_round(cfg, model, trainer, buffer)
        for episode in range(m.eval_episodes):
            start = time.perf_counter()
            _, rewards, _ = _common.run_episode(eval_env, agent, seed=1000 * (seed + 1) + 10 * len(buffer) + episode)
            rows.append({"model": model_name, "seed": int(seed), "transitions": len(buffer), "episode": episode,
                         "episode_return": sum(rewards), "episode_length": len(rewards),
                         "train_s": round(train_s, 2), "eval_s": round(time.perf_counter() - start, 2)})
            log.info("%s", rows[-1])  # an episode of 200 steps plans for about half a minute
        if len(buffer) >= m.max_transitions:
            return rows
        # The agent collects the next transitions in its own (training) episode, which continues
        # across evaluations and restarts when it ends.
        for _ in range(min(m.eval_every, m.max_transitions - len(buffer))):
            if episode_over:
                obs, _ = env.reset()
                agent.reset()
            obs, _, terminated, truncated, _ = mbrl.util.common.step_env_and_add_to_buffer(env, obs, agent, {}, buffer)
            episode_over = terminated or truncated


def summarise(rows: List[Dict], out: pathlib.Path) -> None:
    """``learning_curve.png`` and ``learning_curve_summary.md``: per model and data size, each
    seed's mean evaluation return, then median [min, max] over seeds, and how many seeds scored 200
    in every evaluation episode."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def per_seed(model, n):
        sel = _sweep.cells(rows, model=model, transitions=n)
        seeds = sorted({r["seed"] for r in sel})
        returns = [[float(r["episode_return"]) for r in sel if r["seed"] == s] for s in seeds]
        return [float(np.mean(v)) for v in returns], sum(min(v) >= 200 for v in returns)

    fig, ax = plt.subplots(figsize=(5, 3.6), dpi=90)
    table = []
    for model in sorted({r["model"] for r in rows}):
        steps = sorted({int(r["transitions"]) for r in _sweep.cells(rows, model=model)})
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
    plt.close(fig)
    text = _common.markdown_table(["model", "transitions", "return: median [min, max] over seeds",
                                   "seeds with all episodes at 200"], table)
    (out / "learning_curve_summary.md").write_text(text)
    print(text + f"wrote {out / 'learning_curve.png'}")


if __name__ == "__main__":
    _sweep.main("learning_curve", measure)
