"""Constants fitted on what the planner does with them: k-step open-loop rollouts.

Each expression is found on one-step errors, while the planner rolls the model out for 15-45
steps. Since the expressions are differentiable in their constants, a member's constants can be
fine-tuned by gradient descent (L-BFGS) on the error of open-loop rollouts along the training
trajectories, starting from the one-step fit.
"""
from typing import Callable, List, Optional, Sequence, Tuple

import numpy as np
import scipy.spatial
import torch

from mbrl_symbolic.evaluation import compile_expression, constant_offsets, flat_constants, members_with_constants
from mbrl_symbolic.expression import Expression


def windows(x: np.ndarray, y: np.ndarray, delta: Sequence[bool], horizon: int, limit: int, seed: int = 0
            ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Open-loop windows of ``horizon`` steps along the trajectories in rows ``x`` = [obs, act]
    (N, D) and ``y`` (N, out): row ``j`` follows row ``i`` when its observation is row ``i``'s next
    one (``obs + y`` for delta outputs, ``y`` otherwise) to within 1e-4 of each dimension's spread
    (targets arrive in float32, so equality would break most chains). Returns the windows' start
    observations (W, obs), actions (W, horizon, act) and true next observations (W, horizon, obs):
    at most ``limit`` windows, drawn with ``seed`` from all there are."""
    obs_size = len(delta)
    obs, act = x[:, :obs_size], x[:, obs_size:]
    following = np.where(np.asarray(delta), obs + y[:, :obs_size], y[:, :obs_size])
    scale = np.where(obs.std(axis=0) > 0, obs.std(axis=0), 1.0)
    distance, nearest = scipy.spatial.cKDTree(obs / scale).query(following / scale, distance_upper_bound=1e-4)
    successor = np.where(np.isfinite(distance), nearest, -1)
    starts = []
    for i in range(len(x)):
        chain, j = [], i
        while len(chain) < horizon and j >= 0:
            chain.append(j)
            j = successor[j]
        if len(chain) == horizon:
            starts.append(chain)
    if len(starts) > limit:
        starts = [starts[k] for k in np.sort(np.random.default_rng(seed).choice(len(starts), limit, replace=False))]
    chains = np.array(starts, dtype=np.int64).reshape(-1, horizon)
    return obs[chains[:, 0]].reshape(-1, obs_size), act[chains], following[chains]


def rollout(programs: List, constants: torch.Tensor, start: torch.Tensor, actions: torch.Tensor,
            delta: Sequence[bool], guard: Optional[Callable[[torch.Tensor], torch.Tensor]] = None) -> torch.Tensor:
    """The model's open-loop states (W, horizon, obs) from ``start`` (W, obs) under ``actions``
    (W, horizon, act), with ``programs[o]`` the closure of observation output ``o`` and ``guard``,
    if given, applied to each step's outputs as the planner sees them."""
    state, states = start, []
    for t in range(actions.shape[1]):
        x = torch.cat([state, actions[:, t]], dim=1)
        out = torch.stack([f(x, constants) for f in programs], dim=1)
        if guard is not None:
            out = guard(out)
        state = torch.where(torch.tensor(list(delta)), state + out, out)
        states.append(state)
    return torch.stack(states, dim=1)


def fine_tune(outputs: Sequence[Expression], data: Tuple[np.ndarray, np.ndarray, np.ndarray],
              delta: Sequence[bool], iterations: int, frozen: Sequence[bool] = ()) -> List[Expression]:
    """The observation outputs' expressions of one member (``outputs[:len(delta)]``) with their
    constants fitted by L-BFGS to the open-loop windows ``data`` (see :func:`windows`), each
    dimension's error divided by its variance; outputs marked ``frozen`` (e.g. equations the
    user gave) keep theirs, and the rest (a learned reward) is unchanged. Returns the inputs
    unchanged when there is no window, or when the rollout error does not fall."""
    start, actions, targets = (torch.as_tensor(a, dtype=torch.float64) for a in data)
    obs_outputs = list(outputs[:len(delta)])
    free = [not (o < len(frozen) and frozen[o]) for o in range(len(obs_outputs))]
    if not len(start) or not any(e.constants for e, f in zip(obs_outputs, free) if f):
        return list(outputs)
    programs = [compile_expression(expr, start) for expr, start in zip(obs_outputs, constant_offsets([obs_outputs])[0])]
    initial = torch.tensor(flat_constants([obs_outputs]), dtype=torch.float64)
    mask = torch.tensor([f for e, f in zip(obs_outputs, free) for _ in e.constants], dtype=torch.bool)
    scale = targets.reshape(-1, targets.shape[-1]).var(dim=0).clamp_min(1e-12)

    def loss(c: torch.Tensor) -> torch.Tensor:
        c = torch.where(mask, c, initial)  # frozen constants stay as they are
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
    tuned = members_with_constants([obs_outputs], torch.where(mask, constants.detach(), initial).tolist())[0]
    return tuned + list(outputs[len(delta):])
