"""Every gymnasium MuJoCo v4 env (and on gymnasium 1.x every v5 env) builds through the plugin's
make_env from a composed config (``overrides.env=gym___<Name>-v4``), on the installed mujoco, and
the v4 envs give the numbers they gave on gymnasium 0.29.1; ids the stack cannot build name the
ones it can; the termination functions ``overrides.term_fn`` names."""
import re
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import torch
from hydra import compose, initialize
from packaging.version import Version

from mbrl_symbolic import ConfigError
from mbrl_symbolic.config import register_resolvers
from mbrl_symbolic.envs import SWIMMER_V4_ID, make_env
from mbrl_symbolic.envs.termination_fns import inverted_double_pendulum
from mbrl_symbolic.envs.mujoco_v4 import migrate_predefined_collision

register_resolvers()

MUJOCO = ["Ant", "HalfCheetah", "Hopper", "Humanoid", "HumanoidStandup", "InvertedDoublePendulum",
          "InvertedPendulum", "Pusher", "Reacher", "Swimmer", "Walker2d"]
SWIMMER_XML = Path(gym.envs.mujoco.__file__).parent / "assets" / "swimmer.xml"
GYMNASIUM_1 = Version(gym.__version__) >= Version("1.0")
MUJOCO_4 = Version(mujoco.__version__) >= Version("4")
# gymnasium 1.x refuses Pusher-v4 on mujoco >= 3 (its model needs mujoco 2's contact semantics).
PUSHER_V4_BUILDS = not GYMNASIUM_1


def _composed(*overrides):
    with initialize(version_base="1.1", config_path=None):
        return compose("mbrl_symbolic", overrides=["device=cpu", "overrides=pets_inv_pendulum", "seed=0", *overrides])


def _builds_resets_and_steps(env_id):
    cfg = _composed(f"overrides.env=gym___{env_id}", "overrides.term_fn=no_termination")
    env, term_fn, _ = make_env(cfg)
    obs, _ = env.reset(seed=0)
    next_obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
    assert next_obs.shape == obs.shape == env.observation_space.shape and np.isfinite(reward)
    assert env.spec.max_episode_steps == gym.spec(env_id).max_episode_steps
    assert cfg.overrides.env == f"gym___{env_id}"  # make_env leaves the caller's config alone


@pytest.mark.parametrize("name", [n for n in MUJOCO if n != "Pusher" or PUSHER_V4_BUILDS])
def test_mujoco_v4_env_builds_resets_and_steps(name):
    _builds_resets_and_steps(f"{name}-v4")


@pytest.mark.skipif(not GYMNASIUM_1, reason="the v5 MuJoCo envs came with gymnasium 1.0")
@pytest.mark.parametrize("name", MUJOCO)
def test_mujoco_v5_env_builds_resets_and_steps(name):
    _builds_resets_and_steps(f"{name}-v5")


@pytest.mark.parametrize("env_id", ["HalfCheetah-v2", "Hopper-v3", "Humanoid-v3"])
def test_mujoco_py_ids_name_the_versions_that_build(env_id):
    name = env_id.split("-")[0]
    v5 = f"overrides.env=gym___{name}-v5 (gymnasium >= 1.0; " if GYMNASIUM_1 else ""
    with pytest.raises(ConfigError, match=rf"overrides.env='gym___{env_id}' does not build with gymnasium .*"
                                          rf"Use the same env in a version that builds here: {re.escape(v5)}.*"
                                          rf"overrides.env=gym___{name}-v4 \(the observation and action spaces"):
        make_env(_composed(f"overrides.env=gym___{env_id}"))


@pytest.mark.skipif(PUSHER_V4_BUILDS, reason="gymnasium 0.29 builds Pusher-v4 on mujoco 3")
def test_pusher_v4_names_pusher_v5():
    with pytest.raises(ConfigError, match=r"overrides.env='gym___Pusher-v4' does not build with gymnasium 1\..*"
                                          r"only supported on `mujoco<3`.*: overrides.env=gym___Pusher-v5 \("):
        make_env(_composed("overrides.env=gym___Pusher-v4"))


def _trajectory(env):
    """25 steps of seeded random actions from ``reset(seed=0)``: the last observation's sum and
    absolute sum, and the return."""
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    total = 0.0
    for _ in range(25):
        obs, reward, *_ = env.step(rng.uniform(env.action_space.low, env.action_space.high).astype(np.float32))
        total += reward
    return float(np.sum(obs, dtype=np.float64)), float(np.abs(obs).sum(dtype=np.float64)), float(total)


# _trajectory of every v4 env, measured with gymnasium 0.29.1 and with 1.4.0, both on mujoco 3.17:
# the same to the last bit.
V4_TRAJECTORIES = {
    "Ant": (-1.3458591283095895, 49.29118491611507, 3.1810294397527037),
    "HalfCheetah": (-0.15508578204893553, 48.46523706395421, -15.591087287408222),
    "Hopper": (-5.094742964254985, 10.782364219306725, 18.96199382349833),
    "Humanoid": (567.0602573635879, 1214.272330950842, 128.5335492457104),
    "HumanoidStandup": (373.9978849508678, 1232.085766171025, 732.5898481233812),
    "InvertedDoublePendulum": (7.610487024684951, 15.117541867972653, 123.41673258570214),
    "InvertedPendulum": (1.2110167355104078, 1.9377887296236647, 25.0),
    "Pusher": (0.7303873798493024, 17.555093599000433, -42.823745475655436),
    "Reacher": (6.056725309260162, 11.903289393152045, -20.477422714395544),
    "Swimmer": (1.0713575918359681, 5.724064176639451, 5.570424469644727),
    "Walker2d": (-24.462204139182255, 44.414719059328846, 12.485491017893885),
}
# mujoco 4.0 computes contacts a little differently: the relative change of _trajectory it makes
# (measured with 4.0.0; the pendulums, Reacher and Swimmer are unchanged). Ant's many contacts
# amplify it to 1 % in 25 steps.
MUJOCO_4_CHANGE = {"Ant": 2e-2, "Humanoid": 1e-4, "HumanoidStandup": 1e-4, "HalfCheetah": 1e-11, "Hopper": 1e-11,
                   "Walker2d": 1e-11}


@pytest.mark.parametrize("name", [n for n in MUJOCO if n != "Pusher" or PUSHER_V4_BUILDS])
def test_v4_envs_give_the_numbers_of_gymnasium_029(name):
    env = gym.make(SWIMMER_V4_ID if name == "Swimmer" else f"{name}-v4")
    change = MUJOCO_4_CHANGE.get(name, 0.0) if MUJOCO_4 else 0.0
    assert _trajectory(env) == pytest.approx(V4_TRAJECTORIES[name], rel=max(change, 1e-12), abs=0)


@pytest.mark.skipif(GYMNASIUM_1, reason="gymnasium 1.x's swimmer.xml loads on mujoco 3")
def test_gymnasiums_own_swimmer_needs_the_migration():
    # The reason SWIMMER_V4_ID exists; when this fails, gymnasium's file loads as it is.
    with pytest.raises(ValueError, match="unrecognized attribute: 'collision'"):
        mujoco.MjModel.from_xml_path(str(SWIMMER_XML))


@pytest.mark.skipif(not GYMNASIUM_1, reason="gymnasium 0.29's Swimmer-v4 does not load on mujoco 3")
def test_migrated_swimmer_is_gymnasium_1x_own_swimmer_v4():
    # gymnasium 1.x ships swimmer.xml without the collision option: its Swimmer-v4 is the
    # migrated one, bit for bit, which checks the migration on the stack that needs none.
    assert "collision" not in ElementTree.fromstring(SWIMMER_XML.read_text()).find("option").attrib
    assert _trajectory(gym.make("Swimmer-v4")) == _trajectory(gym.make(SWIMMER_V4_ID))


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


def test_migration_of_a_predefined_collision_model():
    # gymnasium 0.29's swimmer.xml in small (1.x's has no collision option left to migrate).
    text = ('<mujoco><option timestep="0.01" collision="predefined"/><default><geom contype="1"/></default>'
            '<worldbody><geom size="1" conaffinity="1"/></worldbody></mujoco>')
    migrated = ElementTree.fromstring(migrate_predefined_collision(text))
    assert migrated.find("option").attrib == {"timestep": "0.01"}
    assert [(g.get("contype"), g.get("conaffinity")) for g in migrated.iter("geom")] == [("0", "0"), (None, None)]


@pytest.mark.parametrize("version", [4, 5] if GYMNASIUM_1 else [4])
def test_inverted_double_pendulums_termination_is_the_envs(version):
    # Random episodes of the real env: the function ends exactly the transitions the env ends.
    cfg = _composed(f"overrides.env=gym___InvertedDoublePendulum-v{version}",
                    "overrides.term_fn=inverted_double_pendulum")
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
    assert term_fn(torch.zeros(1, 1), torch.full(next_obs[None].shape, float("nan"))).item()


def test_term_fn_names_mbrls_the_plugins_or_a_dotted_path():
    import mbrl.env.termination_fns

    for name, expected in (("hopper", mbrl.env.termination_fns.hopper),
                           ("mbrl_symbolic.envs.termination_fns.inverted_double_pendulum", inverted_double_pendulum)):
        assert make_env(_composed(f"overrides.term_fn={name}"))[1] is expected
    for wrong in ("double_pendulum", "no_such_package.done", "mbrl.env.termination_fns.torch"):
        with pytest.raises(ConfigError, match=rf"overrides.term_fn='{wrong}' is not a termination function: use one "
                                              r"of ant, cartpole, .*inverted_double_pendulum, .*or a dotted path"):
            make_env(_composed(f"overrides.term_fn={wrong}"))
