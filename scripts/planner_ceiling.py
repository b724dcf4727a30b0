"""How well stock PETS's planner does when its model is the simulator itself: MBRL-lib's
``TrajectoryOptimizerAgent`` and CEM, with the config's planner settings, scoring each action
sequence by rolling MuJoCo out from the true state (``mujoco.rollout``, one thread) and applying
the config's termination and reward functions to each step exactly as ``ModelEnv`` does (the
reward of a step after a termination counts 0). With a deterministic simulator every particle is
the same, so one is rolled out per sequence. No model is learned: the episodes are the ceiling a
perfect model would reach under these planner settings, the yardstick for a learned model's
episodes on the same settings.

Needs a MuJoCo env whose observation is its full state ``[qpos, qvel]`` (InvertedPendulum-v4).
Prints each episode's return, length, the cart's extremes and the planning time per step, and
writes ``<out>/planner_ceiling.csv``.

    .venv/bin/python scripts/planner_ceiling.py --episodes 3 --seed 0
"""
import argparse
import csv
import pathlib
import time

import hydra
import mujoco
import mujoco.rollout
import numpy as np
import torch

import mbrl.env.reward_fns
import mbrl.planning

import _common

FIELDS = ["seed", "episode", "return", "steps", "terminated", "x_min", "x_max", "plan_s_per_step"]


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--overrides", nargs="*", default=["overrides=pets_inv_pendulum"],
                        help="Hydra overrides of the mbrl-symbolic config: the env and its planner settings")
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--max-steps", type=int, default=None, help="cut each episode after this many steps")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("exp/planner_ceiling"))
    return parser.parse_args()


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


def main() -> None:
    args = parse_args()
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    cfg = _common.compose([*args.overrides, f"seed={args.seed}", "device=cpu"])
    env, term_fn, reward_fn, _ = _common.random_data(cfg, 0, args.seed)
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
    for episode in range(args.episodes):
        start = time.perf_counter()
        xs, rewards, terminated = _common.run_episode(env, agent, args.seed + episode, args.max_steps, report_every=50)
        rows.append({"seed": args.seed, "episode": episode, "return": sum(rewards), "steps": len(rewards),
                     "terminated": terminated, "x_min": min(xs), "x_max": max(xs),
                     "plan_s_per_step": round((time.perf_counter() - start) / len(rewards), 3)})
        print(rows[-1], flush=True)
    with open(args.out / "planner_ceiling.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    print(f"wrote {args.out / 'planner_ceiling.csv'}")


if __name__ == "__main__":
    main()
