"""How well stock PETS's planner does when its model is the simulator itself: MBRL-lib's
``TrajectoryOptimizerAgent`` and CEM, with the config's planner settings, scoring each action
sequence by rolling MuJoCo out from the true state (``mujoco.rollout``, one thread) and applying
the config's termination and reward functions to each step exactly as ``ModelEnv`` does (the
reward of a step after a termination counts 0). With a deterministic simulator every particle is
the same, so one is rolled out per sequence. No model is learned: the episodes are the ceiling a
perfect model would reach under these planner settings, the yardstick for a learned model's
episodes on the same settings.

Needs a MuJoCo env whose observation is its full state ``[qpos, qvel]`` (InvertedPendulum-v4).
One job per seed: ``measure.episodes`` episodes from ``env.reset(seed=seed + episode)``. Prints
each episode's return, length, the cart's extremes and the planning time per step; the rows of
every job go to ``<measure.out>/planner_ceiling.csv`` and ``planner_ceiling_summary.md``.

    .venv/bin/python scripts/planner_ceiling.py -m seed=0 measure.episodes=3

Settings: scripts/conf/planner_ceiling.yaml (``measure.*``, and any mbrl-symbolic key: the env and
its planner settings, ``overrides=pets_inv_pendulum`` by default); a rerun skips the seeds already
measured (scripts/_sweep.py).
"""
import csv
import pathlib
import time
from typing import Dict, List

import hydra
import mujoco
import mujoco.rollout
import numpy as np
import omegaconf
import torch

import mbrl.env.reward_fns
import mbrl.planning

import _common
import _sweep

FIELDS = ["seed", "episode", "return", "steps", "terminated", "x_min", "x_max", "plan_s_per_step"]


def simulator_objective(env, term_fn, reward_fn):
    """The trajectory evaluation function of ``TrajectoryOptimizerAgent``: ``(obs, actions (P, H, A))``
    to each sequence's total reward (P,), rolled out in MuJoCo from the state ``obs``."""
    sim = env.unwrapped
    model, frame_skip = sim.model, sim.frame_skip
    if env.observation_space.shape[0] != model.nq + model.nv:
        raise ValueError(f"{env.spec.id}'s observation ({env.observation_space.shape[0]} values) is not its "
                         f"full state qpos, qvel ({model.nq} + {model.nv}): the simulator cannot start from it; "
                         "use an env whose observation is its state, e.g. overrides=pets_inv_pendulum")
    data = mujoco.MjData(model)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(model, spec))

    def evaluate(obs: np.ndarray, actions: torch.Tensor) -> torch.Tensor:
        data.qpos[:], data.qvel[:] = obs[:model.nq], obs[model.nq:]
        mujoco.mj_forward(model, data)
        mujoco.mj_getState(model, data, state, spec)
        controls = np.repeat(actions.numpy().astype(np.float64), frame_skip, axis=1)
        states, _ = mujoco.rollout.rollout(model, data, state[None], controls)
        # Each env step is frame_skip physics steps; the full-physics state starts with the time.
        next_obs = torch.as_tensor(states[:, frame_skip - 1::frame_skip, 1:1 + model.nq + model.nv],
                                   dtype=torch.float32)
        total = torch.zeros(len(actions))
        terminated = torch.zeros(len(actions), dtype=torch.bool)
        for t in range(actions.shape[1]):
            rewards = reward_fn(actions[:, t], next_obs[:, t]).view(-1)
            rewards[terminated] = 0
            terminated |= term_fn(actions[:, t], next_obs[:, t]).view(-1)
            total += rewards
        return total

    return evaluate


def measure(cfg: omegaconf.DictConfig) -> List[dict]:
    """``measure.episodes`` episodes of the stock agent planning on the simulator: a row per episode."""
    m, seed = cfg.measure, int(cfg.seed)
    env, term_fn, reward_fn, _ = _common.random_data(cfg, 0, seed)
    # A config that learns its reward has none: take MBRL-lib's known one of the same name.
    reward_fn = reward_fn or getattr(mbrl.env.reward_fns, cfg.overrides.term_fn, None)
    if reward_fn is None:
        raise ValueError(f"no reward function to plan with: the config learns its reward and "
                         f"mbrl.env.reward_fns has no {cfg.overrides.term_fn!r}; use an env whose reward "
                         "MBRL-lib knows, e.g. overrides=pets_inv_pendulum")
    agent_cfg = cfg.algorithm.agent.copy()
    mbrl.planning.complete_agent_cfg(env, agent_cfg)
    agent = hydra.utils.instantiate(agent_cfg)
    agent.set_trajectory_eval_fn(simulator_objective(env, term_fn, reward_fn))
    optimizer = cfg.action_optimizer
    print(f"planner: horizon {cfg.overrides.planning_horizon}, CEM population {optimizer.population_size}, "
          f"{optimizer.num_iterations} iterations")
    rows = []
    for episode in range(m.episodes):
        start = time.perf_counter()
        xs, rewards, terminated = _common.run_episode(env, agent, seed + episode, m.max_steps, report_every=50)
        rows.append({"seed": seed, "episode": episode, "return": sum(rewards), "steps": len(rewards),
                     "terminated": terminated, "x_min": min(xs), "x_max": max(xs),
                     "plan_s_per_step": round((time.perf_counter() - start) / len(rewards), 3)})
        print(rows[-1], flush=True)
    return rows


def summarise(rows: List[Dict], out: pathlib.Path) -> None:
    """``planner_ceiling.csv`` (every episode) and ``planner_ceiling_summary.md``: the returns and
    lengths, median [min, max] over the episodes of all seeds, and how many ended by termination."""
    with open(out / "planner_ceiling.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    text = _common.markdown_table(
        ["episodes", "return", "steps", "ended by termination", "planning s per step"],
        [[len(rows), _common.median_range([r["return"] for r in rows], "{:.1f}"),
          _common.median_range([r["steps"] for r in rows], "{:.0f}"), sum(r["terminated"] for r in rows),
          _common.median_range([r["plan_s_per_step"] for r in rows], "{:.3f}")]])
    (out / "planner_ceiling_summary.md").write_text(text)
    print(text + f"wrote {out / 'planner_ceiling.csv'}")


if __name__ == "__main__":
    _sweep.main("planner_ceiling", measure)
