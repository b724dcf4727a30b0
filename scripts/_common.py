"""What the experiment scripts share, so that each one trains, plans and reports "exactly as PETS
does": the plugin's config composed as ``mbrl-symbolic`` would, random-policy data collected as
``pets.train`` collects it, one training round through MBRL-lib's own trainer, MBRL-lib's CEM agent,
and the "median [min, max] over seeds" cells of every summary table.

Seeding, one convention everywhere: data for seed ``s`` comes from ``make_env`` with
``cfg.seed = s`` (MBRL-lib then seeds the env's reset and its action space, which MBRL-lib's
``RandomAgent`` samples), collected by ``rollout_agent_trajectories`` without re-seeding each
episode; the replay buffer's own generator is seeded with ``s`` as well.
"""
import csv
import pathlib
import time
import warnings
from typing import Callable, Dict, Iterable, List, NamedTuple, Optional, Sequence, Tuple

import gymnasium as gym
import hydra
import numpy as np
import omegaconf
import torch

import mbrl.models
import mbrl.planning
import mbrl.types
import mbrl.util.common
import mbrl.util.replay_buffer

from mbrl_symbolic._compat import allow_mbrl_checkpoints
from mbrl_symbolic.config import register_resolvers, validate
from mbrl_symbolic.envs import make_env

allow_mbrl_checkpoints()  # the scripts reload MBRL-lib's MLP files as the CLI does

# Hydra's notes on version_base and MBRL-lib's `# @package _group_` headers would bury the output.
warnings.filterwarnings("ignore", message=r"\s*version_base")
warnings.filterwarnings("ignore", message=r".*package header")


def compose(overrides: Sequence[str]) -> omegaconf.DictConfig:
    """The CLI's config (``mbrl_symbolic.yaml``) composed with ``overrides``, as ``mbrl-symbolic`` would."""
    register_resolvers()
    with hydra.initialize(version_base="1.1", config_path=None):
        return hydra.compose("mbrl_symbolic", overrides=list(overrides))


def with_overrides(cfg: omegaconf.DictConfig, values: Dict[str, object]) -> omegaconf.DictConfig:
    """A copy of ``cfg`` with ``values`` (dotted key -> value) set, new keys included (e.g.
    ``overrides.process_noise``): one variant of a study."""
    cfg = cfg.copy()
    for key, value in values.items():
        omegaconf.OmegaConf.update(cfg, key, value, merge=False, force_add=True)
    return cfg


def random_data(cfg: omegaconf.DictConfig, n: int, seed: int, capacity: Optional[int] = None
                ) -> Tuple[gym.Env, Callable, Optional[Callable], mbrl.util.ReplayBuffer]:
    """The env (built for ``seed``), its termination and reward functions, and a replay buffer as
    ``pets.train`` creates it (room for ``capacity`` transitions, default ``n``) holding ``n``
    transitions of MBRL-lib's ``RandomAgent``."""
    cfg = cfg.copy()
    omegaconf.OmegaConf.set_struct(cfg, False)
    cfg.seed = seed
    cfg.algorithm.dataset_size = int(capacity or n)
    env, term_fn, reward_fn = make_env(cfg)
    dtype = np.double if cfg.algorithm.get("normalize_double_precision", False) else np.float32
    buffer = mbrl.util.common.create_replay_buffer(
        cfg, env.observation_space.shape, env.action_space.shape, rng=np.random.default_rng(seed),
        obs_type=dtype, action_type=dtype, reward_type=dtype)
    if n:
        mbrl.util.common.rollout_agent_trajectories(env, n, mbrl.planning.RandomAgent(env), {}, replay_buffer=buffer)
    return env, term_fn, reward_fn, buffer


def build_model(cfg: omegaconf.DictConfig, env: gym.Env) -> mbrl.models.OneDTransitionRewardModel:
    """The dynamics model exactly as ``pets.train`` builds it, after the checks ``mbrl-symbolic``
    runs first (``validate``: e.g. MBRL-lib's octal ``model_lr`` in ``pets_inv_pendulum``)."""
    validate(cfg, env)
    return mbrl.util.common.create_one_dim_tr_model(cfg, env.observation_space.shape, env.action_space.shape)


def delta_dims(model: mbrl.models.OneDTransitionRewardModel, obs_size: int) -> List[int]:
    """The observation dimensions ``model`` (MBRL-lib's wrapper) predicts as ``next_obs - obs``."""
    if not model.target_is_delta:
        return []
    return [d for d in range(obs_size) if d not in set(model.no_delta_list)]


def model_targets(model: mbrl.models.OneDTransitionRewardModel, batch: mbrl.types.TransitionBatch) -> np.ndarray:
    """What ``model`` (MBRL-lib's wrapper) learns for ``batch``: ``[delta_obs, reward?]``.

    Args:
        model: the wrapper; its ``target_is_delta``, ``no_delta_list`` and ``learned_rewards``
            say what it learns.
        batch: B transitions.

    Returns:
        np.ndarray: (B, obs_size + learned_rewards) float64 targets: ``next_obs - obs`` per
        observation dimension (``next_obs`` itself for the wrapper's no-delta dimensions), then
        the reward when it is learned.
    """
    obs, _, next_obs, rewards, *_ = batch.astuple()
    target = np.asarray(next_obs, np.float64).copy()
    delta = delta_dims(model, target.shape[-1])
    target[..., delta] -= np.asarray(obs, np.float64)[..., delta]
    if model.learned_rewards:
        target = np.concatenate([target, np.asarray(rewards, np.float64)[..., None]], axis=-1)
    return target


def model_inputs(model: mbrl.models.OneDTransitionRewardModel, obs: np.ndarray, act: np.ndarray) -> torch.Tensor:
    """The inner model's input for raw rows, as the wrapper builds it: ``[obs, act]``, normalised
    when the wrapper normalises (the MLP; the symbolic model takes raw inputs).

    Args:
        model: the wrapper (its ``input_normalizer`` is None when it does not normalise).
        obs, act (np.ndarray): (B, obs_size) and (B, act_size).

    Returns:
        torch.Tensor: (B, obs_size + act_size) float32 on the model's device.
    """
    if model.obs_process_fn is not None:
        raise ValueError("the scripts' envs have no obs_process_fn; this model's wrapper has one")
    x = torch.cat([torch.as_tensor(np.asarray(obs)), torch.as_tensor(np.asarray(act))], dim=-1).to(model.device)
    if model.input_normalizer is not None:
        x = model.input_normalizer.normalize(x)
    return x.float().to(model.device)


def build_trainer(cfg: omegaconf.DictConfig, model: mbrl.models.Model) -> mbrl.models.ModelTrainer:
    return mbrl.models.ModelTrainer(model, optim_lr=cfg.overrides.model_lr, weight_decay=cfg.overrides.model_wd)


def train_round(cfg: omegaconf.DictConfig, model: mbrl.models.Model, trainer: mbrl.models.ModelTrainer,
                buffer: mbrl.util.ReplayBuffer, work_dir: Optional[pathlib.Path] = None) -> float:
    """One PETS training round (``train_model_and_save_model_and_data``); returns its wall seconds."""
    start = time.perf_counter()
    mbrl.util.common.train_model_and_save_model_and_data(model, trainer, cfg.overrides, buffer, work_dir=work_dir)
    return time.perf_counter() - start


def build_agent(cfg: omegaconf.DictConfig, env: gym.Env, model: mbrl.models.Model, term_fn: Callable,
                reward_fn: Optional[Callable]) -> Tuple[mbrl.models.ModelEnv, mbrl.planning.Agent]:
    """``ModelEnv`` and the trajectory-optimiser agent exactly as ``pets.train`` builds them."""
    generator = torch.Generator(device=cfg.device)
    generator.manual_seed(cfg.seed)
    model_env = mbrl.models.ModelEnv(env, model, term_fn, reward_fn, generator=generator)
    agent = mbrl.planning.create_trajectory_optim_agent_for_model(
        model_env, cfg.algorithm.agent, num_particles=cfg.algorithm.num_particles)
    return model_env, agent


class ZeroCostModel(mbrl.models.Ensemble):
    """A dynamics model that costs nothing: it predicts no change of the observation (and a zero
    reward). With it the planner's time per step is CEM's own, the floor a real model is measured
    against (bench.py). Shapes as :class:`mbrl_symbolic.SymbolicEnsemble`'s."""

    def __init__(self, in_size: int, out_size: int, device: str = "cpu", ensemble_size: int = 7):
        super().__init__(ensemble_size, device, "random_model", deterministic=True)
        self.out_size = out_size
        self.weight = torch.nn.Parameter(torch.zeros(1))  # ModelTrainer needs a parameter

    def forward(self, x, rng=None, propagation_indices=None, use_propagation=True):
        shape = x.shape[:-1] if (use_propagation and self.propagation_method) else (self.num_members, *x.shape[-2:-1])
        return x.new_zeros(*shape, self.out_size), None

    def loss(self, model_in, target=None):
        return self.weight.sum() * 0, {}

    def eval_score(self, model_in, target=None):
        return (self.forward(model_in, use_propagation=False)[0] - target) ** 2, {}

    def update(self, model_in, optimizer, target=None):
        return 0.0, {}

    def sample_propagation_indices(self, batch_size, rng):
        return torch.zeros(batch_size, dtype=torch.int64)


def zero_cost_model(cfg: omegaconf.DictConfig, env: gym.Env) -> mbrl.models.OneDTransitionRewardModel:
    """:class:`ZeroCostModel` in MBRL-lib's wrapper, as ``pets.train`` would wrap any model."""
    obs, act = env.observation_space.shape[0], env.action_space.shape[0]
    model = ZeroCostModel(obs + act, obs + int(cfg.algorithm.learned_rewards), cfg.device)
    return mbrl.models.OneDTransitionRewardModel(model, target_is_delta=True, normalize=False,
                                                 learned_rewards=cfg.algorithm.learned_rewards)


class Episode(NamedTuple):
    states: List[float]  # the visited observations' first coordinate, the start included
    rewards: List[float]
    terminated: bool  # ended by the env's termination (not by truncation or ``max_steps``)


def run_episode(env: gym.Env, agent: mbrl.planning.Agent, seed: int, max_steps: Optional[int] = None,
                report_every: Optional[int] = None) -> Episode:
    """One episode of ``agent`` from ``env.reset(seed=seed)``, cut after ``max_steps`` if given;
    every ``report_every`` steps it prints the first coordinate and the time per step so far."""
    obs, _ = env.reset(seed=seed)
    agent.reset()
    states, rewards, terminated, truncated = [float(obs[0])], [], False, False
    start = time.perf_counter()
    while not (terminated or truncated or len(rewards) == max_steps):
        obs, reward, terminated, truncated, _ = env.step(agent.act(obs))
        states.append(float(obs[0]))
        rewards.append(float(reward))
        if report_every and len(rewards) % report_every == 0:
            print(f"step {len(rewards)}: first coordinate {states[-1]:+.3f}, "
                  f"{(time.perf_counter() - start) / len(rewards):.2f} s per step", flush=True)
    return Episode(states, rewards, bool(terminated))


def median_range(values: Sequence[float], fmt: str = "{:.2e}") -> str:
    """The summary cell of every table: ``median [min, max] (n=...)`` over seeds, or ``-``."""
    if not len(values):
        return "-"
    return f"{fmt.format(np.median(values))} [{fmt.format(min(values))}, {fmt.format(max(values))}] (n={len(values)})"


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[object]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def read_rows(path: pathlib.Path) -> List[Dict[str, str]]:
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))

