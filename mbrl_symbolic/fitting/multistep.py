"""Constants fitted on what the planner does with them: k-step open-loop rollouts.

Each expression is found on one-step errors, while the planner rolls the model out for 15-45
steps. Since the expressions are differentiable in their constants, a member's constants can be
fine-tuned by gradient descent (L-BFGS) on the error of open-loop rollouts along the training
trajectories, starting from the one-step fit.
"""
from typing import List, Sequence, Tuple

import numpy as np
import torch

from mbrl_symbolic.evaluation import compile_expression
from mbrl_symbolic.expression import Expression


def windows(x: np.ndarray, y: np.ndarray, delta: Sequence[bool], horizon: int, limit: int
            ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Open-loop windows of ``horizon`` steps along the trajectories in rows ``x`` = [obs, act]
    (N, D) and ``y`` (N, out): row ``j`` follows row ``i`` when its observation is row ``i``'s next
    one (``obs + y`` for delta outputs, ``y`` otherwise). Returns the windows' start observations
    (W, obs), actions (W, horizon, act) and true next observations (W, horizon, obs), at most
    ``limit`` windows, the first ones in row order."""
    obs_size = len(delta)
    obs, act = x[:, :obs_size], x[:, obs_size:]
    following = np.where(np.asarray(delta), obs + y[:, :obs_size], y[:, :obs_size])
    key = {_key(o): i for i, o in enumerate(obs)}
    successor = np.array([key.get(_key(n), -1) for n in following])
    starts, actions, targets = [], [], []
    for i in range(len(x)):
        chain, j = [], i
        for _ in range(horizon):
            if j < 0:
                break
            chain.append(j)
            j = successor[j]
        if len(chain) == horizon:
            starts.append(obs[i])
            actions.append(act[chain])
            targets.append(following[chain])
            if len(starts) == limit:
                break
    return np.array(starts).reshape(-1, obs_size), np.array(actions), np.array(targets)


def _key(row: np.ndarray) -> bytes:
    # The next observation is recomputed as obs + delta: equal to round-off, so compare rounded.
    return np.round(row.astype(np.float64), 9).tobytes()


def rollout(programs: List, constants: torch.Tensor, start: torch.Tensor, actions: torch.Tensor,
            delta: Sequence[bool]) -> torch.Tensor:
    """The model's open-loop states (W, horizon, obs) from ``start`` (W, obs) under ``actions``
    (W, horizon, act), with ``programs[o]`` the closure of observation output ``o``."""
    state, states = start, []
    for t in range(actions.shape[1]):
        x = torch.cat([state, actions[:, t]], dim=1)
        out = torch.stack([f(x, constants) for f in programs], dim=1)
        state = torch.where(torch.tensor(list(delta)), state + out, out)
        states.append(state)
    return torch.stack(states, dim=1)


def fine_tune(outputs: Sequence[Expression], data: Tuple[np.ndarray, np.ndarray, np.ndarray],
              delta: Sequence[bool], iterations: int) -> List[Expression]:
    """The observation outputs' expressions of one member (``outputs[:len(delta)]``) with their
    constants fitted by L-BFGS to the open-loop windows ``data`` (see :func:`windows`), each
    dimension's error divided by its variance; the rest (a learned reward) unchanged. Returns the
    inputs unchanged when there is no window, or when the rollout error does not fall."""
    start, actions, targets = (torch.as_tensor(a, dtype=torch.float64) for a in data)
    obs_outputs = list(outputs[:len(delta)])
    if not len(start) or not any(e.constants for e in obs_outputs):
        return list(outputs)
    programs, offset = [], 0
    for expr in obs_outputs:
        programs.append(compile_expression(expr, offset))
        offset += len(expr.constants)
    initial = torch.tensor([c for e in obs_outputs for c in e.constants], dtype=torch.float64)
    scale = targets.reshape(-1, targets.shape[-1]).var(dim=0).clamp_min(1e-12)

    def loss(c: torch.Tensor) -> torch.Tensor:
        return (((rollout(programs, c, start, actions, delta) - targets) ** 2) / scale).mean()

    constants = initial.clone().requires_grad_(True)
    optimizer = torch.optim.LBFGS([constants], max_iter=iterations, line_search_fn="strong_wolfe")

    def closure():
        optimizer.zero_grad()
        value = loss(constants)
        value.backward()
        return value

    with torch.no_grad():
        before = loss(initial)
    optimizer.step(closure)
    with torch.no_grad():
        after = loss(constants)
    if not torch.isfinite(after) or after >= before:
        return list(outputs)
    values, tuned, offset = constants.detach().tolist(), [], 0
    for expr in obs_outputs:
        tuned.append(expr.with_constants(values[offset: offset + len(expr.constants)]))
        offset += len(expr.constants)
    return tuned + list(outputs[len(delta):])
