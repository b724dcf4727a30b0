"""Small helpers shared by the experiment scripts: Hydra composition of the plugin's config, and
MBRL-lib's own data collection and training calls, so every script trains "exactly as PETS does"."""
import csv
import pathlib
from typing import Dict, Iterable, List, Optional, Sequence

import gymnasium as gym
import hydra
import numpy as np
import omegaconf
import torch

import mbrl.models
import mbrl.planning
import mbrl.util.common
import mbrl.util.replay_buffer

from mbrl_symbolic.envs import make_env  # noqa: F401  (the scripts' env factory; checks the stack)
from mbrl_symbolic.config import register_resolvers


def compose(overrides: Sequence[str]) -> omegaconf.DictConfig:
    """The CLI's config (``mbrl_symbolic.yaml``) composed with ``overrides``, as ``mbrl-symbolic`` would."""
    register_resolvers()
    with hydra.initialize(version_base="1.1", config_path=None):
        return hydra.compose("mbrl_symbolic", overrides=list(overrides))


def new_buffer(cfg: omegaconf.DictConfig, env: gym.Env, capacity: int, seed: int) -> mbrl.util.ReplayBuffer:
    """A replay buffer exactly as ``pets.train`` creates it, with room for ``capacity`` transitions."""
    cfg = cfg.copy()
    omegaconf.OmegaConf.set_struct(cfg, False)
    cfg.algorithm.dataset_size = int(capacity)
    dtype = np.double if cfg.algorithm.get("normalize_double_precision", False) else np.float32
    return mbrl.util.common.create_replay_buffer(
        cfg, env.observation_space.shape, env.action_space.shape, rng=np.random.default_rng(seed),
        obs_type=dtype, action_type=dtype, reward_type=dtype,
    )


def collect_random(env: gym.Env, buffer: mbrl.util.ReplayBuffer, steps: int, seed: int) -> None:
    """``steps`` transitions of MBRL-lib's RandomAgent (uniform actions), seeded by ``seed``."""
    env.reset(seed=seed)
    env.action_space.seed(seed)
    mbrl.util.common.rollout_agent_trajectories(env, steps, mbrl.planning.RandomAgent(env), {}, replay_buffer=buffer)


def build_model(cfg: omegaconf.DictConfig, env: gym.Env) -> mbrl.models.OneDTransitionRewardModel:
    """The dynamics model exactly as ``pets.train`` builds it."""
    return mbrl.util.common.create_one_dim_tr_model(cfg, env.observation_space.shape, env.action_space.shape)


def build_trainer(cfg: omegaconf.DictConfig, model: mbrl.models.Model) -> mbrl.models.ModelTrainer:
    return mbrl.models.ModelTrainer(model, optim_lr=cfg.overrides.model_lr, weight_decay=cfg.overrides.model_wd)


def train(cfg: omegaconf.DictConfig, model: mbrl.models.Model, trainer: mbrl.models.ModelTrainer,
          buffer: mbrl.util.ReplayBuffer, work_dir: Optional[pathlib.Path] = None) -> None:
    """One PETS training round (``train_model_and_save_model_and_data``)."""
    mbrl.util.common.train_model_and_save_model_and_data(model, trainer, cfg.overrides, buffer, work_dir=work_dir)


def set_threads(torch_threads: int) -> None:
    torch.set_num_threads(torch_threads)


def read_rows(path: pathlib.Path) -> List[Dict[str, str]]:
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def append_rows(path: pathlib.Path, rows: Iterable[Dict[str, object]], fields: Sequence[str]) -> None:
    """Appends ``rows`` to the CSV at ``path`` (header written once), so runs can resume."""
    rows = list(rows)
    new = not path.exists()
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(fields))
        if new:
            writer.writeheader()
        writer.writerows(rows)
