"""What the user knows: equations read safely, known outputs not searched (used as written or with
refitted constants), suggested equations among the candidates."""
import numpy as np
import pytest
import torch

from conftest import FAST_TOY_ARGS, run_cli
from mbrl_symbolic import SymbolicEnsemble
from mbrl_symbolic.checks import ConfigError
from mbrl_symbolic.parsing import ParseError, parse

NAMES = ["x", "x_dot", "theta", "theta_dot", "force"]


@pytest.mark.parametrize("text, nodes", [
    ("x + 0.02*x_dot", [("add",), ("var", 0), ("mul",), ("const", 0.02), ("var", 1)]),
    ("-sin(theta)**2", [("neg",), ("square",), ("sin",), ("var", 2)]),
    ("aq(force, 2*theta) / pi", [("div",), ("aq",), ("var", 4), ("mul",), ("const", 2.0), ("var", 2),
                                 ("const", np.pi)]),
    ("max(x, 1e-3) ** 1.5", [("pow",), ("fmax",), ("var", 0), ("const", 1e-3), ("const", 1.5)]),
])
def test_equations_are_read_into_expressions(text, nodes):
    assert list(parse(text, NAMES).nodes) == nodes


@pytest.mark.parametrize("text, message", [
    ("__import__('os').system('touch PWNED')", "not allowed"),
    ("open('/etc/passwd')", "not allowed"),
    ("eval('1')", "not allowed"),
    ("x.__class__", "not allowed"),
    ("(lambda: 1)()", "not allowed"),
    ("[c for c in 'ab']", "not allowed"),
    ("x if theta else 1", "not allowed"),
    ("x < 1", "not allowed"),
    ("sin(x, theta)", "takes 1 plain argument"),
    ("sin(x=1)", "takes 1 plain argument"),
    ("sin(*x)", "takes 1 plain argument"),
    ("2 ** 10 ** 10", "beyond"),
    ("x ** 1000", "beyond"),
    ("1e999", "not a finite number"),
    ("velocity + 1", "unknown name 'velocity'"),
    ("f'{x}'", "not allowed"),
    ("x +", "is not an equation"),
    ("(" * 300 + "x" + ")" * 300, "is not an equation|too large"),
    ("x" + " + x" * 6000, "at most"),
    ("", "non-empty"),
])
def test_hostile_and_malformed_equations_are_refused(text, message):
    with pytest.raises(ParseError, match=message):
        parse(text, NAMES)


def _cartpole_rows(n, seed=0):
    """Rows of a cartpole-like law: x' = x + 0.02 x_dot, others smooth in the inputs."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, (2, n, 5))
    delta = np.stack([0.02 * x[..., 1], 0.2 * x[..., 4], 0.02 * x[..., 3], np.sin(x[..., 2]) + 0.3 * x[..., 4]], -1)
    return torch.tensor(x), torch.tensor(delta)


def _ensemble(**kwargs):
    counting = {"_target_": "test_symbolic_ensemble.CountingSINDy", "degree": 2, "n_frequencies": 1}
    return SymbolicEnsemble(in_size=5, out_size=4, device="cpu", regressor=counting, ensemble_size=2,
                            variables={"learned_rewards": False, "env": "cartpole_continuous"}, priors=kwargs)


def test_known_outputs_are_not_searched_and_read_as_written():
    from test_symbolic_ensemble import CountingSINDy

    CountingSINDy.fits = 0
    ens = _ensemble(known_equations={"x": "x + 0.02*x_dot", "theta": "theta + 0.02*theta_dot"})
    x, y = _cartpole_rows(40)
    ens.update(x, target=y)
    assert [str(e) for e in ens.equations()[::2]] == ["Eq(x', x + 0.02*x_dot)", "Eq(theta', theta + 0.02*theta_dot)"]
    assert CountingSINDy.fits == 2 * 2  # 2 members x the 2 outputs nobody knew


def test_known_structures_get_their_constants_refitted():
    ens = _ensemble(known_equations={"x": "x + 0.01*x_dot"}, known_mode="refit")
    x, y = _cartpole_rows(40)
    ens.update(x, target=y)
    assert str(ens.equations(digits=6)[0]) == "Eq(x', x + 0.02*x_dot)"


def test_a_suggested_equation_joins_the_candidates():
    operon = {"_target_": "mbrl_symbolic.regressors.OperonRegressor", "allowed_symbols": "add,mul,constant,variable",
              "population_size": 20, "generations": 2, "max_evaluations": 100, "objectives": ["r2", "length"],
              "n_threads": 1, "max_length": 5}
    ens = SymbolicEnsemble(in_size=5, out_size=4, device="cpu", regressor=operon, ensemble_size=2,
                           variables={"learned_rewards": False, "env": "cartpole_continuous"},
                           priors={"seed_equations": {"theta_dot": ["theta_dot + 0.9*sin(theta) + 0.1*force"]}})
    x, y = _cartpole_rows(200)
    ens.update(x, target=y)  # a search this small cannot find sin(theta); the suggestion can, refitted
    assert str(ens.equations(digits=4)[3]) == "Eq(theta_dot', 0.3*force + theta_dot + 1.0*sin(theta))"


@pytest.mark.parametrize("given, message", [
    ({"x": "__import__('os')"}, "known_equations.x: .*not allowed"),
    ({"velocity": "x"}, "unknown output.*velocity"),
    ({"x": "x + y"}, "unknown name 'y'"),
])
def test_bad_known_equations_are_configuration_errors(given, message):
    with pytest.raises(ConfigError, match=message):
        _ensemble(known_equations=given)


def test_a_hostile_equation_on_the_command_line_stops_the_run_with_one_message(tmp_path):
    out = run_cli([*FAST_TOY_ARGS, "dynamics_model.priors.known_equations={s: \"__import__('os').system('touch PWNED')\"}"],
                  tmp_path)
    text = out.stdout + out.stderr
    assert out.returncode == 2, text[-2000:]
    assert "not allowed in an equation" in text and "Traceback" not in text
    assert not (tmp_path / "PWNED").exists() and not list(tmp_path.rglob("replay_buffer.npz"))


@pytest.mark.parametrize("exponent", ["2", "3", "4", "0.5", "-1", "-2", "-3", "-4", "-0.5", "1", "2.5", "-5"])
def test_written_powers_are_read_as_the_sympy_forms_are(exponent):
    import sympy

    from mbrl_symbolic.algebra import from_sympy

    symbols = sympy.symbols("x0:5", real=True)
    expected = from_sympy(sympy.Pow(symbols[0], sympy.Rational(exponent)), symbols)
    assert parse(f"x ** {exponent}", NAMES) == expected
    assert parse(f"x ** ({exponent})", NAMES) == expected
