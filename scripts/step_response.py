"""A saved model's step response: what the planner believes about a sustained action.

Input: the run folder of a stock PETS run (`mbrl-symbolic ...`; `pets.train` saves the model there at
every training round) of the symbolic model or of MBRL-lib's MLP ensemble (`dynamics_model=gaussian_mlp_ensemble`),
so the two models' beliefs can be set side by side. From the env's reset state, each elite of the
saved model is rolled out open-loop under a constant action for `measure.steps` steps (each member
from its own predicted state, rewards counted until it predicts termination, as MBRL-lib's
`ModelEnv` counts them), and the env itself runs under the same action. The actions: zero, the action box's high and low corners, and
each action dimension alone at its bound. A model the planner can exploit shows here as a return it
predicts but the env does not give, or a termination it does not foresee.

One job per run folder (`measure.run_dir`); the rows of every job go to `<measure.out>/step_response.csv`
(per run, action, source and step: the observation, the reward, whether still running) and
`<measure.out>/step_response_summary.md` (per run and action: steps run and return, the env's and
the elites'; and the observation furthest from the env's at the env's last step, in standard deviations
of that observation in the run's replay buffer).

    .venv/bin/python scripts/step_response.py measure.run_dir=exp/hop/pets/default/gym___Hopper-v4/<date>/<time>

Settings: scripts/conf/step_response.yaml (`measure.*`; the model, its env and its settings are the
run's own, from `<measure.run_dir>/.hydra/config.yaml`).
"""
import csv
import pathlib
from typing import Dict, List

import hydra
import numpy as np
import omegaconf
import torch

import _common
import _sweep
from mbrl_symbolic.envs import make_env

# The summary's columns: an ``action`` row's fields, with their headers.
SUMMARY = {"action": "action", "env_steps": "env: steps", "env_return": "env: return", "elite_steps": "elites: steps",
           "elite_return": "elites: return, median [range]",
           "furthest": "furthest observation at the env's last step"}


def constant_actions(space) -> Dict[str, np.ndarray]:
    """Zero, the box's high and low corners, and each dimension alone at its bounds, by name."""
    zero = np.zeros(space.shape, dtype=space.dtype)
    actions = {"zero": zero, "all high": space.high.copy(), "all low": space.low.copy()}
    for d in range(space.shape[0]):
        for label, bound in (("high", space.high), ("low", space.low)):
            action = zero.copy()
            action[d] = bound[d]
            if not any(np.array_equal(action, a) for a in actions.values()):  # one action dimension: a corner
                actions[f"act_{d} {label}"] = action
    return actions


def env_response(env, action: np.ndarray, steps: int, seed: int):
    """(T + 1, obs) states and (T,) rewards of the env under ``action``, T <= steps (it may end)."""
    obs, _ = env.reset(seed=seed)
    states, rewards = [obs], []
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(action)
        states.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            break
    return np.array(states, dtype=np.float64), np.array(rewards, dtype=np.float64)


def _elites(ensemble) -> List[int]:
    """The members the planner uses: the elites, or all of them where the ensemble has none set."""
    elites = ensemble.elite_models
    return list(range(ensemble.num_members)) if elites is None else [int(m) for m in elites]


def model_response(model, term_fn, reward_fn, start: np.ndarray, action: np.ndarray, steps: int):
    """(E, steps + 1, obs) states, (E, steps) rewards (0 once a member predicts termination) and
    (E,) steps each member runs, for every elite of ``model`` (MBRL-lib's wrapper)."""
    ens, n_obs = model.model, start.shape[0]
    members = _elites(ens)
    obs = np.repeat(start[None].astype(np.float64), len(members), axis=0)
    act = np.repeat(action[None], len(members), axis=0)
    delta = _common.delta_dims(model, n_obs)
    states, rewards = [obs], []
    running, ran = np.ones(len(members), dtype=bool), np.full(len(members), steps)
    for t in range(steps):
        x = _common.model_inputs(model, obs, act)
        # One row per elite on its own member: an (E, 1, D) batch gives member m the row x[m].
        batch = torch.zeros((ens.num_members, 1, x.shape[-1]), dtype=x.dtype)
        batch[members, 0] = x
        with torch.no_grad():
            out = ens.forward(batch, use_propagation=False)[0][members, 0].double().numpy()
        nxt = out[:, :n_obs].copy()
        nxt[:, delta] += obs[:, delta]
        act_t, nxt_t = torch.as_tensor(act), torch.as_tensor(nxt, dtype=torch.float32)
        reward = out[:, n_obs] if model.learned_rewards else reward_fn(act_t, nxt_t).squeeze(-1).double().numpy()
        ended = term_fn(act_t, nxt_t).squeeze(-1).numpy().astype(bool)
        rewards.append(np.where(running, reward, 0.0))
        ran[running & ended] = t + 1
        running &= ~ended
        obs = nxt
        states.append(obs)
    return np.stack(states, axis=1), np.stack(rewards, axis=1), ran


def measure(cfg: omegaconf.DictConfig) -> List[dict]:
    """The run's elites and the env under each constant action: a ``step`` row per action, source
    and step, and an ``action`` row per action for the summary."""
    m = cfg.measure
    run_dir = pathlib.Path(hydra.utils.to_absolute_path(m.run_dir))
    run_cfg = omegaconf.OmegaConf.load(run_dir / ".hydra" / "config.yaml")
    steps = m.steps or int(run_cfg.overrides.planning_horizon)
    env, term_fn, reward_fn = make_env(run_cfg)
    model = _common.build_model(run_cfg, env)
    model.load(run_dir)  # the wrapper's: the MLP's input normaliser too
    scale = np.load(run_dir / "replay_buffer.npz")["obs"].std(axis=0).clip(1e-12)
    names = [f"obs_{d}" for d in range(scale.shape[0])]
    members = _elites(model.model)

    rows = []
    for label, action in constant_actions(env.action_space).items():
        env_states, env_rewards = env_response(env, action, steps, m.seed)
        states, rewards, ran = model_response(model, term_fn, reward_fn, env_states[0], action, steps)
        common = {"part": "step", "run": str(run_dir), "action": label}
        for t, state in enumerate(env_states):
            rows.append({**common, "source": "env", "step": t, **dict(zip(names, map(float, state))),
                         "reward": float(env_rewards[t - 1]) if t else "", "running": True})
        for i, member in enumerate(members):
            for t in range(steps + 1):
                rows.append({**common, "source": f"member {member}", "step": t,
                             **dict(zip(names, map(float, states[i, t]))),
                             "reward": float(rewards[i, t - 1]) if t else "", "running": bool(t <= ran[i])})
        last = len(env_rewards)
        gap = np.abs(np.median(states[:, last], axis=0) - env_states[last]) / scale
        worst = int(np.argmax(gap))
        returns = rewards.sum(axis=1)
        rows.append({"part": "action", "run": str(run_dir), "action": label, "elites": members, "env_steps": last,
                     "env_return": f"{env_rewards.sum():.2f}", "elite_steps": " ".join(str(int(r)) for r in ran),
                     "elite_return": f"{np.median(returns):.2f} [{returns.min():.2f}, {returns.max():.2f}]",
                     "furthest": f"{names[worst]}: {env_states[last, worst]:.3g} against "
                                 f"{states[:, last, worst].min():.3g} to {states[:, last, worst].max():.3g} "
                                 f"({gap[worst]:.1f} sd)"})
        print(" | ".join(str(rows[-1][k]) for k in SUMMARY), flush=True)
    return rows


def summarise(rows: List[Dict], out: pathlib.Path) -> None:
    """``step_response.csv`` (every ``step`` row) and ``step_response_summary.md`` (per run and action)."""
    steps = _sweep.cells(rows, part="step")
    fields = ["run", "action", "source", "step", *[k for k in steps[0] if k.startswith("obs_")], "reward", "running"]
    with open(out / "step_response.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(steps)
    table = [[r["run"], r["elites"], *(r[k] for k in SUMMARY)] for r in _sweep.cells(rows, part="action")]
    (out / "step_response_summary.md").write_text(_common.markdown_table(["run", "elites", *SUMMARY.values()], table))
    print(f"wrote {out}/step_response.csv and step_response_summary.md")


if __name__ == "__main__":
    _sweep.main("step_response", measure)
