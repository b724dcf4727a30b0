"""Every gymnasium 0.29.1 MuJoCo v4 env builds through the plugin's make_env from a composed
config (``overrides.env=gym___<Name>-v4``), on the installed mujoco (3.x)."""
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from hydra import compose, initialize

from mbrl_symbolic.config import register_resolvers
from mbrl_symbolic.envs import SWIMMER_V4_ID, make_env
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
