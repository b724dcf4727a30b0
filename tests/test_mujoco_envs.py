"""Every gymnasium 0.29.1 MuJoCo v4 env builds through the plugin's make_env from a composed
config (``overrides.env=gym___<Name>-v4``), on the installed mujoco (3.x); the termination
functions ``overrides.term_fn`` names."""
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import torch
from hydra import compose, initialize

from mbrl_symbolic import ConfigError
from mbrl_symbolic.config import register_resolvers
from mbrl_symbolic.envs import SWIMMER_V4_ID, make_env
from mbrl_symbolic.envs.termination_fns import inverted_double_pendulum
from mbrl_symbolic.envs.mujoco_v4 import migrate_predefined_collision

register_resolvers()

MUJOCO_V4 = ["Ant", "HalfCheetah", "Hopper", "Humanoid", "HumanoidStandup", "InvertedDoublePendulum",
             "InvertedPendulum", "Pusher", "Reacher", "Swimmer", "Walker2d"]
SWIMMER_XML = Path(gym.envs.mujoco.__file__).parent / "assets" / "swimmer.xml"


@pytest.mark.parametrize("name", MUJOCO_V4)
def test_mujoco_v4_env_builds_resets_and_steps(name):
    with initialize(version_base="1.1", config_path=None):
        cfg = compose("mbrl_symbolic", overrides=["device=cpu", "overrides=pets_inv_pendulum", f"overrides.env=gym___{name}-v4",
                                                  "overrides.term_fn=no_termination", "seed=0"])
    env, term_fn, _ = make_env(cfg)
    obs, _ = env.reset(seed=0)
    next_obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
    assert next_obs.shape == obs.shape == env.observation_space.shape and np.isfinite(reward)
    assert env.spec.max_episode_steps == gym.spec(f"{name}-v4").max_episode_steps
    assert cfg.overrides.env == f"gym___{name}-v4"  # make_env leaves the caller's config alone


def test_gymnasiums_own_swimmer_needs_the_migration():
    # The reason SWIMMER_V4_ID exists; when this fails, gymnasium's file loads as it is.
    with pytest.raises(ValueError, match="unrecognized attribute: 'collision'"):
        mujoco.MjModel.from_xml_path(str(SWIMMER_XML))


def test_migrated_swimmer_has_gymnasiums_spaces_and_no_contacts():
    ours, theirs = gym.make(SWIMMER_V4_ID), gym.spec("Swimmer-v4")
    assert ours.spec.max_episode_steps == theirs.max_episode_steps and ours.spec.reward_threshold == theirs.reward_threshold
    assert ours.observation_space.shape == (8,) and ours.action_space.shape == (2,)
    model = ours.unwrapped.model
    assert not model.geom_contype.any() and not model.geom_conaffinity.any()
    ours.reset(seed=0)
    for _ in range(50):
        ours.step(ours.action_space.sample())
        assert ours.unwrapped.data.ncon == 0  # "predefined" with no <pair>: nothing collides


def test_migration_leaves_other_models_alone():
    text = '<mujoco><option timestep="0.01"/><worldbody><geom size="1" contype="1"/></worldbody></mujoco>'
    assert migrate_predefined_collision(text) == text
    migrated = ElementTree.fromstring(migrate_predefined_collision(SWIMMER_XML.read_text()))
    assert "collision" not in migrated.find("option").attrib
    assert [g.get("contype") for g in migrated.iter("geom") if "contype" in g.attrib] == ["0"]


def _composed(*overrides):
    with initialize(version_base="1.1", config_path=None):
        return compose("mbrl_symbolic", overrides=["device=cpu", "overrides=pets_inv_pendulum", "seed=0", *overrides])


def test_inverted_double_pendulums_termination_is_the_envs():
    # Random episodes of the real env: the function ends exactly the transitions the env ends.
    cfg = _composed("overrides.env=gym___InvertedDoublePendulum-v4", "overrides.term_fn=inverted_double_pendulum")
    env, term_fn, _ = make_env(cfg)
    assert cfg.overrides.term_fn == "inverted_double_pendulum"  # the caller's config keeps the name
    rng = np.random.default_rng(0)
    obs, acts, ended = [], [], []
    for episode in range(100):
        env.reset(seed=episode)
        while True:
            act = rng.uniform(-1, 1, 1).astype(np.float32)
            next_obs, _, terminated, truncated, _ = env.step(act)
            obs.append(next_obs), acts.append(act), ended.append(terminated)
            if terminated or truncated:
                break
    done = term_fn(torch.as_tensor(np.array(acts)), torch.as_tensor(np.array(obs)))
    assert done.shape == (len(obs), 1) and done.dtype == torch.bool
    assert done[:, 0].tolist() == ended and sum(ended) == 100
    assert term_fn(torch.zeros(1, 1), torch.full((1, 11), float("nan"))).item()


def test_term_fn_names_mbrls_the_plugins_or_a_dotted_path():
    import mbrl.env.termination_fns

    for name, expected in (("hopper", mbrl.env.termination_fns.hopper),
                           ("mbrl_symbolic.envs.termination_fns.inverted_double_pendulum", inverted_double_pendulum)):
        assert make_env(_composed(f"overrides.term_fn={name}"))[1] is expected
    for wrong in ("double_pendulum", "no_such_package.done", "mbrl.env.termination_fns.torch"):
        with pytest.raises(ConfigError, match=rf"overrides.term_fn='{wrong}' is not a termination function: use one "
                                              r"of ant, cartpole, .*inverted_double_pendulum, .*or a dotted path"):
            make_env(_composed(f"overrides.term_fn={wrong}"))
