"""Constants fitted on what the planner does with them: k-step open-loop rollouts.

Each expression is found on one-step errors, while the planner rolls the model out for 15-45
steps. Since the expressions are differentiable in their constants, a member's constants can be
fine-tuned by gradient descent (L-BFGS) on the error of open-loop rollouts along the training
trajectories, starting from the one-step fit, with the one-step error on the member's own rows
kept in the loss. The windows come from the trajectories in the round's rows, split by time: the
first two thirds of each trajectory tune, the last third checks, so tuned constants are kept only
where they roll out better on states the tuning did not see (:func:`split_windows`).
"""
from typing import Callable, List, Optional, Sequence, Tuple

import numpy as np
import scipy.spatial
import torch

from mbrl_symbolic.evaluation import compile_expression, constant_offsets, flat_constants, members_with_constants
from mbrl_symbolic.expression import Expression

Windows = Tuple[np.ndarray, np.ndarray, np.ndarray]


def _next_observations(x: np.ndarray, y: np.ndarray, delta: Sequence[bool]) -> np.ndarray:
    """Each row's next observation (N, obs): ``obs + y`` for delta outputs, ``y`` otherwise."""
    obs_size = len(delta)
    return np.where(np.asarray(delta), x[:, :obs_size] + y[:, :obs_size], y[:, :obs_size])


def trajectories(x: np.ndarray, y: np.ndarray, delta: Sequence[bool]) -> List[List[int]]:
    """The trajectories in rows ``x`` = [obs, act] (N, D) and ``y`` (N, out), in any order, each as
    its row indices in time order: row ``j`` follows row ``i`` when its observation is row ``i``'s
    next one (``obs + y`` for delta outputs, ``y`` otherwise) to within 1e-4 of each dimension's
    spread (targets arrive in float32, so equality would break most chains). A trajectory starts
    at a row that follows no other (rows on a cycle without such a start are left out)."""
    obs, following = x[:, :len(delta)], _next_observations(x, y, delta)
    scale = np.where(obs.std(axis=0) > 0, obs.std(axis=0), 1.0)
    distance, nearest = scipy.spatial.cKDTree(obs / scale).query(following / scale, distance_upper_bound=1e-4)
    successor = np.where(np.isfinite(distance), nearest, -1)
    has_predecessor = np.zeros(len(x), dtype=bool)
    has_predecessor[successor[successor >= 0]] = True
    found = []
    for first in np.flatnonzero(~has_predecessor):
        chain, j, seen = [], int(first), set()
        while j >= 0 and j not in seen:
            chain.append(j)
            seen.add(j)
            j = int(successor[j])
        found.append(chain)
    return found


def _windows(x: np.ndarray, y: np.ndarray, delta: Sequence[bool], chains: List[List[int]], horizon: int,
             limit: int, seed: int) -> Windows:
    """The windows of row indices ``chains`` (each ``horizon`` long) as start observations (W, obs),
    actions (W, horizon, act) and true next observations (W, horizon, obs), at most ``limit`` of
    them drawn with ``seed``."""
    obs_size = len(delta)
    obs, act, following = x[:, :obs_size], x[:, obs_size:], _next_observations(x, y, delta)
    if len(chains) > limit:
        chains = [chains[k] for k in np.sort(np.random.default_rng(seed).choice(len(chains), limit, replace=False))]
    index = np.array(chains, dtype=np.int64).reshape(len(chains), horizon)
    return obs[index[:, 0]].reshape(-1, obs_size), act[index], following[index]


def windows(x: np.ndarray, y: np.ndarray, delta: Sequence[bool], horizon: int, limit: int, seed: int = 0
            ) -> Windows:
    """Every open-loop window of ``horizon`` steps along the :func:`trajectories` in rows ``x`` and
    ``y``: start observations (W, obs), actions (W, horizon, act) and true next observations
    (W, horizon, obs), at most ``limit`` windows drawn with ``seed`` from all there are."""
    chains = [t[s:s + horizon] for t in trajectories(x, y, delta) for s in range(len(t) - horizon + 1)]
    return _windows(x, y, delta, chains, horizon, limit, seed)


def split_windows(x: np.ndarray, y: np.ndarray, delta: Sequence[bool], horizon: int, limit: int, seed: int = 0
                  ) -> Tuple[Windows, Windows]:
    """The windows of :func:`windows` split by time within each trajectory: ``(tune, check)``, the
    windows that end within the first two thirds of their trajectory and those that start in its
    last third (windows across the boundary are in neither), at most ``limit`` of each. The
    checking windows hold later states than any tuning window of their trajectory, as the
    planner's rollouts reach states beyond its data."""
    tune, check = [], []
    for t in trajectories(x, y, delta):
        boundary = (2 * len(t)) // 3
        tune += [t[s:s + horizon] for s in range(boundary - horizon + 1)]
        check += [t[s:s + horizon] for s in range(boundary, len(t) - horizon + 1)]
    return (_windows(x, y, delta, tune, horizon, limit, seed),
            _windows(x, y, delta, check, horizon, limit, seed + 1))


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


def _programs(obs_outputs: Sequence[Expression]) -> List:
    return [compile_expression(e, k) for e, k in zip(obs_outputs, constant_offsets([obs_outputs])[0])]


def _normalised(error: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """Squared ``error`` (..., dims) over each dimension's variance in ``targets``, averaged."""
    return ((error ** 2) / targets.reshape(-1, targets.shape[-1]).var(dim=0).clamp_min(1e-12)).mean()


def rollout_error(outputs: Sequence[Expression], data: Windows, delta: Sequence[bool]) -> float:
    """A member's open-loop NMSE on the windows ``data`` (see :func:`windows`): each step's squared
    error per observation dimension over the dimension's variance in the windows, averaged; NaN
    without a window, inf where a rollout diverges."""
    obs_outputs = list(outputs[:len(delta)])
    start, actions, targets = (torch.as_tensor(a, dtype=torch.float64) for a in data)
    if not len(start):
        return float("nan")
    constants = torch.tensor(flat_constants([obs_outputs]), dtype=torch.float64)
    with torch.no_grad():
        value = float(_normalised(rollout(_programs(obs_outputs), constants, start, actions, delta) - targets, targets))
    return value if np.isfinite(value) else float("inf")


def fine_tune(outputs: Sequence[Expression], data: Windows, delta: Sequence[bool], iterations: int,
              frozen: Sequence[bool] = (), one_step: Optional[Tuple[np.ndarray, np.ndarray]] = None
              ) -> List[Expression]:
    """The observation outputs' expressions of one member (``outputs[:len(delta)]``) with their
    constants fitted by L-BFGS to the open-loop windows ``data`` (see :func:`windows`), each
    dimension's error divided by its variance, plus, with ``one_step`` = (x (N, D), y (N, out)),
    the one-step NMSE of each observation output on those rows, so that constants that roll out
    well on a few windows cannot give up the one-step fit. Outputs marked ``frozen`` (e.g.
    equations the user gave) keep their constants, and the rest (a learned reward) is unchanged.
    Returns the inputs unchanged when there is no window, or when the loss does not fall."""
    start, actions, targets = (torch.as_tensor(a, dtype=torch.float64) for a in data)
    obs_outputs = list(outputs[:len(delta)])
    free = [not (o < len(frozen) and frozen[o]) for o in range(len(obs_outputs))]
    if not len(start) or not any(e.constants for e, f in zip(obs_outputs, free) if f):
        return list(outputs)
    programs = _programs(obs_outputs)
    initial = torch.tensor(flat_constants([obs_outputs]), dtype=torch.float64)
    mask = torch.tensor([f for e, f in zip(obs_outputs, free) for _ in e.constants], dtype=torch.bool)
    if one_step is not None:
        x_rows = torch.as_tensor(one_step[0], dtype=torch.float64)
        y_rows = torch.as_tensor(one_step[1][:, :len(delta)], dtype=torch.float64)

    def loss(c: torch.Tensor) -> torch.Tensor:
        c = torch.where(mask, c, initial)  # frozen constants stay as they are
        value = _normalised(rollout(programs, c, start, actions, delta) - targets, targets)
        if one_step is not None:
            value = value + _normalised(torch.stack([f(x_rows, c) for f in programs], dim=1) - y_rows, y_rows)
        return value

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
