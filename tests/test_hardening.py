"""Faults a researcher meets: bad configuration, bad data, hostile model files, interrupts, and
reruns that must reproduce."""
import csv
import json
import pathlib
import signal
import subprocess
import time

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import TINY_OPERON, TINY_OPERON_OVERRIDES, python_command, run_cli
from mbrl_symbolic import ModelFileError, SymbolicEnsemble
from mbrl_symbolic.persistence import MODEL_FNAME

FAST_TOY = ["algorithm.initial_exploration_steps=30", "overrides.num_steps=20", "overrides.cem_population_size=60",
            "overrides.cem_num_iters=3", "overrides.num_epochs_train_model=3", *TINY_OPERON_OVERRIDES]


# ---------------------------------------------------------------- configuration errors
@pytest.mark.parametrize("override, message", [
    ("dynamics_model.ensemble_size=0", "dynamics_model.ensemble_size must be an integer >= 1, got 0"),
    ("overrides.num_elites=9", "overrides.num_elites=9: more elites than dynamics_model.ensemble_size=7"),
    ("dynamics_model.regressor.allowed_symbols='add,mul,frobnicate'", "unknown symbol(s) 'frobnicate'"),
    ("dynamics_model.regressor._target_=no.such.Regressor", "cannot build no.such.Regressor"),
    ("dynamics_model.regressor._target_=builtins.dict", "has no fit() method"),
    ("dynamics_model.in_size=5", "dynamics_model.in_size=5: this environment needs 2"),
    ("++dynamics_model.regressor.max_evaluations=-1", "max_evaluations must be an integer >= 1 or null, got -1"),
    ("overrides.cem_population_size=-3", "overrides.cem_population_size must be an integer >= 1, got -3"),
    ("overrides.validation_ratio=1.5", "validation_ratio must be a number in [0, 1), got 1.5"),
    ("dynamics_model.propagation_method=ts_inf", "propagation_method='ts_inf'"),
    ("torch_num_threads=0", "torch_num_threads must be an integer >= 1, got 0"),
    ("algorithm.normalize=true", "algorithm.normalize=true: SymbolicEnsemble standardises its inputs itself"),
    ("+dynamics_model.no_such_key=1", "unexpected keyword argument 'no_such_key'"),
    ("dynamics_model.selection.rule=bogus", "Invalid value 'bogus', expected one of [one_se, paired_se, best, bic, mdl]"),
    ("dynamics_model=symbolicc", "Could not find 'dynamics_model/symbolicc'"),
    ("dynamics_model.budget.search_rows=1", "dynamics_model.budget.search_rows must be an integer >= 2 or null"),
    ("dynamics_model.reuse.tolerance=-1", "dynamics_model.reuse.tolerance must be a number >= 0 or null, got -1"),
])
def test_bad_configuration_exits_with_one_clear_message(tmp_path, override, message):
    out = run_cli([*FAST_TOY, override], tmp_path)
    text = out.stdout + out.stderr
    assert out.returncode == 2, text[-2000:]
    assert message in text
    assert "Traceback" not in text
    assert not list(tmp_path.rglob("replay_buffer.npz"))  # failed before collecting any data


def test_mbrl_lib_s_octal_learning_rate_stops_an_mlp_run_not_a_symbolic_one(tmp_path):
    # MBRL-lib 0.2.0's pets_inv_pendulum.yaml: `model_lr: 00143` is the integer 99, on which the MLP diverges.
    inv_pendulum = ["overrides=pets_inv_pendulum", "algorithm.initial_exploration_steps=20", "overrides.num_steps=1",
                    "overrides.cem_population_size=20", "overrides.cem_num_iters=1", "algorithm.num_particles=5",
                    "overrides.planning_horizon=2", "overrides.num_epochs_train_model=1"]
    out = run_cli([*inv_pendulum, "dynamics_model=gaussian_mlp_ensemble"], tmp_path)
    text = out.stdout + out.stderr
    assert out.returncode == 2 and "Traceback" not in text, text[-2000:]
    assert "overrides.model_lr=99: mbrl.models.GaussianMLP trains with this learning rate" in text
    assert "pass overrides.model_lr=0.00143" in text
    symbolic = run_cli([*inv_pendulum, *TINY_OPERON_OVERRIDES], tmp_path)
    assert symbolic.returncode == 0, (symbolic.stdout + symbolic.stderr)[-2000:]  # the symbolic model has no learning rate


def test_a_bug_keeps_its_traceback(tmp_path):
    """Only configuration errors get the one-message exit; a bug inside a constructor is not one."""
    out = run_cli(["dynamics_model._target_=broken_targets.ModelWithABug", *FAST_TOY], tmp_path,
                  pythonpath=pathlib.Path(__file__).parent)
    text = out.stdout + out.stderr
    assert out.returncode == 1, text[-2000:]
    assert "Traceback" in text and "ZeroDivisionError" in text


def test_configuration_errors_are_told_from_bugs():
    from hydra.errors import InstantiationException
    from omegaconf.errors import MissingMandatoryValue

    from mbrl_symbolic.checks import ConfigError
    from mbrl_symbolic.cli import config_error_message

    def wrapped(cause):
        try:
            raise InstantiationException("Error in call to target 'x.Y'") from cause
        except InstantiationException as e:
            return e

    assert config_error_message(wrapped(ConfigError("dynamics_model.x must be > 0"))) == "dynamics_model.x must be > 0"
    assert config_error_message(wrapped(ImportError("no module x"))).startswith("Error in call")
    assert config_error_message(wrapped(TypeError("__init__() got an unexpected keyword argument 'z'")))
    assert config_error_message(MissingMandatoryValue("Missing mandatory value: overrides.env"))
    for bug in (ZeroDivisionError("division by zero"), TypeError("unsupported operand type(s) for +"),
                KeyError("elite"), ValueError("a ValueError from inside a library")):
        assert config_error_message(wrapped(bug)) == ""
        assert config_error_message(bug) == ""


@pytest.mark.parametrize("override, asset", [
    ("overrides=pets_halfcheetah", "half_cheetah.xml"),
    ("overrides=pets_pusher", "pusher.xml"),
    ("overrides=pets_reacher", "pusher.xml"),  # mbrl 0.2.0's Reacher3DEnv loads pusher.xml
])
def test_env_whose_mujoco_model_the_mbrl_wheel_lacks_names_the_fix(tmp_path, override, asset):
    import mbrl.env
    if (pathlib.Path(mbrl.env.__file__).parent / "assets" / asset).exists():
        pytest.skip("this MBRL-lib install ships mbrl/env/assets")
    out = run_cli([override], tmp_path)
    text = out.stdout + out.stderr
    assert out.returncode == 2, text[-2000:]
    assert asset in text and "source checkout" in text and "Traceback" not in text


def test_mujoco_py_env_names_the_v4_replacement(tmp_path):
    out = run_cli(["algorithm=mbpo", "overrides=mbpo_halfcheetah"], tmp_path)
    text = out.stdout + out.stderr
    assert out.returncode == 2, text[-2000:]
    assert "overrides.env=gym___HalfCheetah-v4" in text and "Traceback" not in text


# ---------------------------------------------------------------- numerical faults
@pytest.mark.parametrize("scale", [1e-6, 1.0, 1e6])
def test_extreme_magnitudes_fit_and_predict_finitely(scale):
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, (1, 80, 2)) * scale
    y = np.stack([x[0, :, 1] * 0.5, x[0, :, 0] * x[0, :, 1] / scale], -1)[None]
    ens = SymbolicEnsemble(in_size=2, out_size=2, device="cpu", regressor=TINY_OPERON, ensemble_size=1)
    ens.update(torch.tensor(x, dtype=torch.float32), target=torch.tensor(y, dtype=torch.float32))
    pred = ens.forward(torch.tensor(x[0], dtype=torch.float32), use_propagation=False)[0][0]
    assert torch.isfinite(pred).all()
    nmse = ((pred.double() - torch.tensor(y[0])) ** 2).mean(0) / torch.tensor(y[0]).var(0)
    assert (nmse < 0.05).all(), nmse


def test_fewer_transitions_than_members():
    ens = SymbolicEnsemble(in_size=2, out_size=2, device="cpu", regressor=TINY_OPERON, ensemble_size=7)
    x = torch.tensor([[0.1, 0.2], [0.3, -0.5], [0.7, 0.1]])
    y = torch.stack([x[:, 1], x[:, 0] * 2], -1)
    ens.update(x.expand(7, 3, 2), target=y.expand(7, 3, 2))
    pred = ens.predict(x.numpy(), clip=False)  # no member has out-of-bag rows: each fits all three
    assert ens.fit_rounds == 1 and np.allclose(pred, y.numpy(), atol=1e-3)


def test_all_rows_non_finite_is_explained():
    ens = SymbolicEnsemble(in_size=2, out_size=2, device="cpu", regressor=TINY_OPERON, ensemble_size=1)
    ens.update(torch.full((1, 4, 2), float("nan")), target=torch.zeros(1, 4, 2))
    with pytest.raises(ValueError, match="no finite training transition"):
        ens.forward(torch.zeros(2, 2))


# ---------------------------------------------------------------- model files
@pytest.fixture(scope="module")
def saved_model(tmp_path_factory):
    ens = SymbolicEnsemble(in_size=2, out_size=2, device="cpu", regressor=TINY_OPERON, ensemble_size=2)
    x = torch.randn(2, 40, 2)
    ens.update(x, target=torch.stack([x[..., 1], torch.sin(x[..., 0])], -1))
    folder = tmp_path_factory.mktemp("model")
    ens.save(folder)
    return folder / MODEL_FNAME


def _load(text_or_bytes, tmp_path):
    (tmp_path / MODEL_FNAME).write_bytes(text_or_bytes if isinstance(text_or_bytes, bytes) else text_or_bytes.encode())
    ens = SymbolicEnsemble(in_size=2, out_size=2, device="cpu", regressor=TINY_OPERON, ensemble_size=2)
    ens.load(tmp_path)
    return ens


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_fuzzed_model_files_load_or_fail_cleanly(saved_model, tmp_path, data):
    original = saved_model.read_bytes()
    kind = data.draw(st.sampled_from(["truncate", "flip", "splice"]))
    if kind == "truncate":
        blob = original[: data.draw(st.integers(0, len(original) - 1))]
    elif kind == "flip":
        blob = bytearray(original)
        for _ in range(data.draw(st.integers(1, 8))):
            i = data.draw(st.integers(0, len(blob) - 1))
            blob[i] = data.draw(st.integers(0, 255))
        blob = bytes(blob)
    else:
        i = data.draw(st.integers(0, len(original)))
        blob = original[:i] + data.draw(st.binary(max_size=40)) + original[i:]
    try:
        ens = _load(blob, tmp_path)
    except ModelFileError:
        return
    out = ens.forward(torch.randn(5, 2), use_propagation=False)[0]  # a file that loads must work
    assert torch.isfinite(out).all()


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=20)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(json_values)
def test_arbitrary_json_is_refused(tmp_path, value):
    with pytest.raises(ModelFileError):
        _load(json.dumps(value), tmp_path)


@pytest.mark.parametrize("payload", [
    "[" * 100_000 + "]" * 100_000,  # deeper than Python's recursion limit
    '{"format": "mbrl_symbolic.SymbolicEnsemble", "version": 1, "members": "__import__(\'os\').system(\'touch PWNED\')"}',
])
def test_hostile_files_run_nothing(tmp_path, payload, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ModelFileError):
        _load(payload, tmp_path)
    assert not (tmp_path / "PWNED").exists()


def test_expression_naming_import_is_refused(saved_model, tmp_path):
    doc = json.loads(saved_model.read_text())
    doc["members"][0][0] = [["__import__"], ["const", 0.0]]
    with pytest.raises(ModelFileError, match="unknown operator '__import__'"):
        _load(json.dumps(doc), tmp_path)


# ---------------------------------------------------------------- interrupts and reruns
def test_interrupt_leaves_a_loadable_run_folder(tmp_path):
    import mbrl.util.common
    import omegaconf

    # Rounds after the first keep its laws and take a fraction of a second; a large planner makes the
    # run spend its steps planning, in Python, where the signal lands (inside a long Operon search a
    # signal waits for the search, and on a loaded machine one was seen not to end the run at all).
    # 200 steps: planning goes on for seconds after the first round, whatever the machine's speed.
    args = [f"root_dir={tmp_path}", "device=cpu", "algorithm.initial_exploration_steps=30", "overrides.num_steps=200",
            "overrides.cem_population_size=3000", "overrides.cem_num_iters=5", "overrides.num_epochs_train_model=2",
            *TINY_OPERON_OVERRIDES]
    # pytest-xdist's workers ignore SIGINT, and a child inherits that (Python then installs no
    # KeyboardInterrupt handler): the run gets the default disposition a user's shell gives it.
    proc = subprocess.Popen(python_command("-m", "mbrl_symbolic", *args), cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.time() + 300
        while time.time() < deadline and proc.poll() is None and not list(tmp_path.rglob("equations.json")):
            time.sleep(0.2)
        assert list(tmp_path.rglob("equations.json")), "first training round never finished: " + _tail(proc)
        time.sleep(1.0)
        # The signal must reach a run that is going: one that ended first would leave a complete folder.
        assert proc.poll() is None, "the run ended before the interrupt: " + _tail(proc)
        proc.send_signal(signal.SIGINT)
        for _ in range(24):  # on a loaded machine a first signal was once seen not to end the run: again
            try:
                output = proc.communicate(timeout=5)[0]
                break
            except subprocess.TimeoutExpired:
                proc.send_signal(signal.SIGINT)
        else:
            output = proc.communicate(timeout=5)[0]
    finally:  # a run that ignored the signal must not outlive the test
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    # Nothing catches the interrupt: Python ends with KeyboardInterrupt's traceback and exits by SIGINT.
    assert proc.returncode == -signal.SIGINT and "KeyboardInterrupt" in output, output[-3000:]
    run_dir = next(tmp_path.rglob("equations.json")).parent
    results = run_dir / "results.csv"
    steps = [int(float(row["env_step"])) for row in csv.DictReader(results.open())] if results.exists() else []
    assert max(steps, default=0) < 200, steps  # it stopped short of its 200 configured steps
    cfg = omegaconf.OmegaConf.load(run_dir / ".hydra" / "config.yaml")
    cfg.device = "cpu"
    model = mbrl.util.common.create_one_dim_tr_model(cfg, (1,), (1,), model_dir=run_dir)
    # PETS refits (and saves the model and the buffer) every 10 steps, 20 times in all: a finished run
    # would leave 20 rounds and 30 + 190 transitions.
    assert 1 <= model.model.fit_rounds < 20 and np.isfinite(model.model.predict(np.zeros((4, 2)), clip=False)).all()
    buffer = mbrl.util.common.create_replay_buffer(cfg, (1,), (1,), load_dir=run_dir)
    assert 30 <= buffer.num_stored < 220
    json.loads((run_dir / "equations.json").read_text())


def _tail(proc: subprocess.Popen) -> str:
    """The last output of ``proc``, once it has ended (stopped, if it had not)."""
    if proc.poll() is None:
        proc.kill()
    return proc.communicate(timeout=60)[0][-3000:]


def test_same_seed_reproduces_results_and_equations(tmp_path):
    runs = []
    for name in ("a", "b"):
        root = tmp_path / name
        root.mkdir()
        out = run_cli(FAST_TOY + ["seed=5"], root)
        assert out.returncode == 0, out.stderr[-2000:]
        run_dir = next(root.rglob("results.csv")).parent
        with open(run_dir / "results.csv") as f:
            rows = list(csv.reader(f))
        runs.append((rows, json.loads((run_dir / "equations.json").read_text())))
    assert runs[0] == runs[1]
