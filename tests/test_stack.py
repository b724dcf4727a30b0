"""The stacks the plugin runs on (gymnasium 0.29.1 with mujoco 3, gymnasium 1.x with mujoco 3 or 4):
the stack check, MBRL-lib 0.2.0 adapted to gymnasium 1.x, and the plugin's env registration,
each as a user meets it. `make test` runs these on the default stack, `make smoke-gym029` on 0.29.1."""
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import omegaconf
import pytest
from packaging.version import Version

from mbrl_symbolic import _compat
from mbrl_symbolic.envs import make_env

GYMNASIUM_1 = Version(gym.__version__) >= Version("1.0")


def _python(code: str, tmp_path, fake_dist=None) -> subprocess.CompletedProcess:
    """Runs ``code`` in a fresh interpreter outside the clone, as a user's script; ``fake_dist``
    ``(name, version)`` puts a distribution's metadata first on the path, exactly as if pip had
    installed that version."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    if fake_dist is not None:
        dist, version = fake_dist
        meta = tmp_path / f"{dist.replace('-', '_')}-{version}.dist-info"
        meta.mkdir()
        (meta / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: {version}\n")
        env["PYTHONPATH"] = str(tmp_path)
    return subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize("version", ["0.29.1", "1.0.0", "1.4.0", "1.9.2"])
def test_stack_check_accepts_gymnasium_029_and_1x(tmp_path, version):
    out = _python("from mbrl_symbolic._compat import check_stack; check_stack()", tmp_path, ("gymnasium", version))
    assert out.returncode == 0, out.stderr


@pytest.mark.parametrize("version", ["0.28.1", "0.29.0", "2.0.0"])
def test_stack_check_refuses_other_gymnasiums_and_names_the_fix(tmp_path, version):
    out = _python("from mbrl_symbolic._compat import check_stack; check_stack()", tmp_path, ("gymnasium", version))
    assert out.returncode != 0 and "IncompatibleStackError" in out.stderr
    assert f"gymnasium {version} is installed, mbrl-symbolic needs gymnasium>=0.29.1,<2" in out.stderr
    assert "pip install --no-deps mbrl==0.2.0" in out.stderr and "'gymnasium>=0.29.1,<2'" in out.stderr


def test_the_installed_stack_passes_the_check():
    _compat.check_stack()


@pytest.mark.parametrize("order", ["mbrl first", "plugin first"])
def test_mbrls_cartpole_resets_through_gymnasiums_wrappers(tmp_path, order):
    # gymnasium 1.x's TimeLimit passes options=None to every reset; MBRL-lib 0.2.0's CartPoleEnv
    # took only a seed. Importing the plugin adapts it, before or after MBRL-lib is imported.
    imports = ["import mbrl.env.cartpole_continuous as cartpole", "import mbrl_symbolic"]
    code = "; ".join([*(imports if order == "mbrl first" else imports[::-1]),
                      "import gymnasium as gym",
                      "env = gym.wrappers.TimeLimit(cartpole.CartPoleEnv(), max_episode_steps=200)",
                      "print(env.reset(seed=0)[0].tolist()); print(cartpole.CartPoleEnv().reset(seed=0)[0].tolist())",
                      *(["print(cartpole.CartPoleEnv().reset(seed=0, options={})[0].tolist())"] if GYMNASIUM_1 else [])])
    out = _python(code, tmp_path)
    assert out.returncode == 0, out.stderr
    starts = out.stdout.split("\n")[:3 if GYMNASIUM_1 else 2]
    assert len(set(starts)) == 1  # the seed still decides the start state


def test_cartpole_continuous_runs_through_make_env():
    cfg = omegaconf.OmegaConf.create({"seed": 0, "overrides": {
        "env": "cartpole_continuous", "term_fn": "cartpole", "trial_length": 200}})
    env, term_fn, _ = make_env(cfg)
    obs, _ = env.reset(seed=0)
    steps = 0
    while True:
        obs, _, terminated, truncated, _ = env.step(np.array([1.0], dtype=np.float32))
        steps += 1
        if terminated or truncated:
            break
    assert terminated and 5 < steps < 200  # pushed one way, the pole falls
    obs, _ = env.reset()  # after the episode, as PETS resets it
    assert abs(obs).max() <= 0.05


def test_mbrls_mujoco_handler_reads_and_restores_the_state_through_the_wrappers():
    # MBRL-lib's MujocoEnvHandler (rollout_env, FreezeMujoco; used by mbrl.diagnostics) reached
    # data and set_state through the wrappers, which gymnasium 1.x no longer forwards.
    import mbrl.util

    cfg = omegaconf.OmegaConf.create({"seed": 0, "overrides": {"env": "gym___InvertedPendulum-v4",
                                                               "term_fn": "inverted_pendulum"}})
    env, *_ = make_env(cfg)
    handler = mbrl.util.create_handler(cfg)
    assert handler.is_correct_env_type(env)
    env.reset(seed=0)
    obs, *_ = env.step(np.array([0.05], dtype=np.float32))
    state = handler.get_current_state(env)
    plan = np.full((5, 1), 0.05, dtype=np.float32)
    rolled, rewards, _ = handler.rollout_env(env, obs, lookahead=5, agent=None, plan=plan)
    assert rolled.shape == (6, 4) and len(rewards) == 5 and np.all(rolled[1:] != obs)
    after = handler.get_current_state(env)  # rollout_env froze the env: the same state and step count
    np.testing.assert_array_equal(np.concatenate(after[0]), np.concatenate(state[0]))
    assert after[1] == state[1] == 1
    first, *_ = env.step(plan[0])
    handler.set_env_state(state, env)
    second, *_ = env.step(plan[0])
    np.testing.assert_array_equal(first, second)


REGISTERS = ("import gymnasium as gym; env = gym.make('mbrl_symbolic/Toy1D-v0'); env.reset(seed=0); "
             "env.step(env.action_space.sample()); print(env.spec.max_episode_steps, "
             "sorted(m for m in ('omegaconf', 'torch', 'mbrl') if m in sys.modules))")


@pytest.mark.parametrize("before", ["import mbrl_symbolic", "import gymnasium; import mbrl_symbolic.expression"])
def test_importing_the_plugin_registers_its_envs(tmp_path, before):
    # Before or after gymnasium, any part of the plugin: the import registers the envs and
    # imports none of the plugin's heavy dependencies.
    out = _python(f"import sys; {before}; {REGISTERS}", tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split("\n")[0] == "10 []"


def test_gymnasiums_module_syntax_registers_the_envs(tmp_path):
    # gymnasium's "module:id" imports the module first: the one way to name the plugin's envs
    # without importing it on gymnasium 1.x, which loads no plugin entry points.
    out = _python("import gymnasium as gym; env = gym.make('mbrl_symbolic:mbrl_symbolic/Swimmer-v4'); "
                  "print(env.observation_space.shape)", tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "(8,)"


@pytest.mark.skipif(GYMNASIUM_1, reason="gymnasium 1.x loads no `gymnasium.envs` entry points")
def test_gymnasium_029_registers_the_envs_through_the_entry_point(tmp_path):
    # gymnasium 0.29 loads the plugin's `gymnasium.envs` entry point on its own import: nothing of
    # mbrl_symbolic is imported first.
    out = _python(f"import sys; {REGISTERS}", tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split("\n")[0] == "10 []"


@pytest.mark.skipif(not GYMNASIUM_1, reason="gymnasium 0.29 registers the envs on its own import")
def test_gymnasium_1x_alone_does_not_know_the_plugin(tmp_path):
    # Why importing the plugin registers: when this fails, gymnasium loads entry points again.
    out = _python(f"import sys; {REGISTERS}", tmp_path)
    assert out.returncode != 0 and "NamespaceNotFound" in out.stderr
