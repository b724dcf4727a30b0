"""Evaluation: Operon's own evaluator, sympy and numpy as oracles for the compiled torch graphs,
and the guard between the expressions and the planner."""
import concurrent.futures
import pathlib

import numpy as np
import pyoperon
import pytest
import sympy
import torch
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from conftest import TINY_OPERON, random_trees
from mbrl_symbolic import SymbolicEnsemble
from mbrl_symbolic.algebra import to_sympy
from mbrl_symbolic.evaluation import (CompiledEvaluator, OutputGuard, TracedEvaluator, compile_expression, constant_offsets,
                                      flat_constants, members_with_constants)
from mbrl_symbolic.expression import Expression, ExpressionError
from mbrl_symbolic.regressors import OperonRegressor
from mbrl_symbolic.regressors.operon import tree_expression

UNARY = ["Abs", "Acos", "Asin", "Atan", "Cbrt", "Ceil", "Cos", "Cosh", "Exp", "Floor", "Log", "Logabs", "Log1p",
         "Sin", "Sinh", "Sqrt", "Sqrtabs", "Square", "Tan", "Tanh"]
BINARY = ["Add", "Sub", "Mul", "Div", "Aq", "Pow", "Powabs", "Fmin", "Fmax"]
# The plugin evaluates these with their argument clamped to [-1, 1], where Operon gives NaN.
CLAMPED = {"Acos": np.arccos, "Asin": np.arcsin}


def _evaluate(e: Expression, x: torch.Tensor) -> torch.Tensor:
    return compile_expression(e, 0)(x, torch.tensor(e.constants, dtype=x.dtype))


def _operon_case(name: str, arity: int, weights=(1.0, 2.0, 0.5)):
    """An Operon tree ``name`` over the variables X1.. (postfix: first child just left of its parent)."""
    rng = np.random.default_rng(0)
    # float32-exact inputs in [-3, 3] and special points, where every operator is exercised
    # inside and outside its real domain (log, sqrt of negatives give NaN in both; acos, asin: CLAMPED).
    X = np.concatenate([rng.uniform(-3, 3, (500, 3)), [[0.0, 1.0, -1.0], [0.5, -0.5, 2.0], [1e-3, 3.0, -3.0]]])
    X = X.astype(np.float32).astype(np.float64)
    ds = pyoperon.Dataset(np.asfortranarray(X))
    variables = sorted(ds.Variables, key=lambda v: v.Index)
    leaves = []
    for k in range(arity):
        leaf = pyoperon.Node.Variable(weights[k])
        leaf.HashValue = variables[k].Hash
        leaves.append(leaf)
    parent = pyoperon.Node(getattr(pyoperon.NodeType, name))
    parent.Arity = arity
    tree = pyoperon.Tree([*reversed(leaves), parent]).UpdateNodes()
    reference = pyoperon.Evaluate(pyoperon.DispatchTable(), tree, ds, pyoperon.Range(0, len(X))).reshape(-1)
    return tree, {v.Hash: v.Name for v in variables}, X, reference.astype(np.float64)


@pytest.mark.parametrize("name, arity", [*((n, 1) for n in UNARY), *((n, 2) for n in BINARY),
                                         # Operon's one-child forms (-a, 1/a, a) and n-ary forms
                                         ("Sub", 1), ("Div", 1), ("Add", 1), ("Mul", 1),
                                         ("Add", 3), ("Sub", 3), ("Mul", 3), ("Div", 3)])
def test_every_operon_operator_matches_operon_itself(name, arity):
    tree, variables, X, reference = _operon_case(name, arity)
    got = _evaluate(tree_expression(tree, variables, 3), torch.tensor(X)).numpy()
    assert np.isfinite(reference).sum() > len(X) // 5  # the case really exercises the operator
    if name in CLAMPED:
        outside = np.abs(X[:, 0]) > 1
        assert outside.any() and np.isnan(reference[outside]).all()
        reference = np.where(outside, CLAMPED[name](np.sign(X[:, 0])), reference)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(reference))
    finite = np.isfinite(reference)
    np.testing.assert_allclose(got[finite], reference[finite], rtol=2e-5, atol=2e-5)


@settings(max_examples=150, deadline=None)
@given(random_trees(), st.lists(st.floats(-3, 3), min_size=3, max_size=3))
def test_torch_matches_sympy(nodes, point):
    e = Expression(tuple(nodes), 3)
    got = float(_evaluate(e, torch.tensor([point], dtype=torch.float64))[0])
    try:  # the point's values as constants: every intermediate value must stay a finite real number
        ref = float(to_sympy(e, [sympy.Float(v) for v in point], real=True))
    except (ExpressionError, TypeError, ValueError, ArithmeticError):
        return  # outside the real domain (log of a negative, 1/0): torch's NaN/inf is the guard's business
    assert got == pytest.approx(ref, rel=1e-6, abs=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_a_fitted_operon_model_matches_its_predict(seed, dtype):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-2, 2, (300, 3))
    y = np.cos(2 * X[:, 0]) * np.exp(np.abs(X[:, 1]) / 3) + X[:, 2] / (X[:, 0] + 3)
    est = OperonRegressor(allowed_symbols="add,sub,mul,div,aq,pow,constant,variable,sin,cos,exp,abs,sqrt,log,tanh",
                          population_size=200, generations=40, max_evaluations=20000, optimizer_iterations=2,
                          n_threads=1, random_state=seed).fit(X, y)
    X_test = rng.uniform(-2, 2, (2000, 3))
    ref = est.predict(X_test).astype(np.float64)
    x = torch.tensor(X_test, dtype=dtype)
    e = est.expression_
    compiled = CompiledEvaluator([[e]])
    with torch.no_grad():  # the planner's path, in the rows' precision
        fast = compiled.routed([0], x, torch.tensor(e.constants, dtype=torch.float64),
                               torch.zeros(len(x), dtype=torch.int64))
    assert compiled.build_seconds is not None
    finite = np.isfinite(ref)
    tol = 1e-5 if dtype == torch.float64 else 1e-4
    for got in (_evaluate(e, x), fast[:, 0]):
        got = got.double().numpy()
        np.testing.assert_allclose(got[finite], ref[finite], rtol=tol, atol=tol * np.abs(ref[finite]).max())


def test_gradients_with_respect_to_inputs_and_constants():
    e = Expression((("mul",), ("const", 2.0), ("sin",), ("var", 0)), 1)
    x = torch.tensor([[0.3], [1.1]], dtype=torch.float64, requires_grad=True)
    c = torch.tensor(e.constants, dtype=torch.float64, requires_grad=True)
    compile_expression(e, 0)(x, c).sum().backward()
    torch.testing.assert_close(x.grad[:, 0], 2.0 * torch.cos(x.detach()[:, 0]))
    torch.testing.assert_close(c.grad, torch.sin(x.detach()[:, 0]).sum().reshape(1))


@settings(max_examples=40, deadline=None)
@given(st.lists(random_trees(depth=3), min_size=6, max_size=6), st.sampled_from([1, 5, 333]),
       st.sampled_from([torch.float32, torch.float64]))
def test_traced_members_match_their_closures(trees, batch, dtype):
    evaluator = TracedEvaluator([[Expression(tuple(t), 3) for t in trees[i:i + 2]] for i in (0, 2, 4)])
    x = torch.randn(batch, 3, dtype=dtype)
    c = torch.tensor(evaluator.initial_constants, dtype=torch.float64)
    for m in range(3):
        torch.testing.assert_close(evaluator.member(m, x, c), evaluator.untraced(m, x, c), equal_nan=True)


special = st.sampled_from([0.0, -0.0, 1e-30, -1e-30, 1e30, -1e30, 88.0, 710.0, -1.0, 1.0, np.pi / 2])
rows = st.lists(st.lists(st.one_of(special, st.floats(-1e3, 1e3)), min_size=3, max_size=3), min_size=1, max_size=8)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(random_trees(depth=5), min_size=4, max_size=4), rows,
       st.sampled_from([None, "random_model", "fixed_model", "expectation"]))
def test_the_guard_replaces_exactly_the_non_finite_values_and_clips_the_rest(trees, inputs, method):
    ens = SymbolicEnsemble(in_size=3, out_size=2, device="cpu", regressor=TINY_OPERON, ensemble_size=2,
                           propagation_method=method)
    state = ens.get_extra_state()
    state["members"] = [[list(map(list, t)) for t in trees[:2]], [list(map(list, t)) for t in trees[2:]]]
    low, high, fallback = np.array([-50.0, -5.0]), np.array([50.0, 7.0]), np.array([1.5, -2.0])
    state["output_low"], state["output_high"], state["output_fallback"] = low.tolist(), high.tolist(), fallback.tolist()
    state["elite_models"] = [1, 0]
    ens.set_extra_state(state)
    x = torch.tensor(inputs, dtype=torch.float64)
    # The unguarded members through their closures, then the guard's rule written out here.
    members = ens.expressions()
    raw = np.stack([np.stack([_evaluate(e, x).numpy() for e in members[m]], -1) for m in (1, 0)])
    positions = torch.arange(len(x)) % 2
    if method == "random_model":  # the positions forward() draws from the same generator state
        positions = ens.sample_propagation_indices(len(x), torch.Generator().manual_seed(0))
    if method is None:
        raw = raw[[1, 0]]
    elif method == "expectation":
        raw = raw.mean(axis=0)
    else:
        raw = raw[positions.numpy(), np.arange(len(x))]
    expected = np.clip(np.where(np.isfinite(raw), raw, fallback), low, high)
    ens.guard.nonfinite_outputs.zero_()
    out = ens.forward(x, rng=torch.Generator().manual_seed(0), propagation_indices=positions)[0].detach()
    np.testing.assert_allclose(out.numpy(), expected, rtol=1e-12, atol=0)
    assert int(ens.guard.nonfinite_outputs) == int((~np.isfinite(raw)).sum())


def _members(trees, n_members=3, n_outputs=2):
    it = iter(trees)
    return [[Expression(tuple(next(it)), 3) for _ in range(n_outputs)] for _ in range(n_members)]


fast_rows = st.lists(st.lists(st.one_of(st.sampled_from([0.0, -0.0, 1.0, -1.0, 1e-30, np.pi / 2, 710.0]),
                                        st.floats(-3, 3)), min_size=3, max_size=3), min_size=1, max_size=40)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(random_trees(depth=4), min_size=6, max_size=6), fast_rows, st.integers(0, 2**31))
@example([[("const", 0.0)]] * 5 + [[("sin",), ("atan",), ("sqrt",), ("var", 2)]], [[0.0, 0.0, -1.0]], 0)  # NaN, not -1
def test_the_compiled_path_equals_the_torch_path(trees, inputs, seed):
    members = _members(trees)
    compiled, traced = CompiledEvaluator(members), TracedEvaluator(members)
    c = torch.tensor(traced.initial_constants, dtype=torch.float64)
    x = torch.tensor(inputs, dtype=torch.float64)
    positions = torch.randint(2, (len(x),), generator=torch.Generator().manual_seed(seed))
    guards = [OutputGuard(2, 10.0) for _ in range(2)]
    for g in guards:
        g.set_band(np.array([-5.0, -50.0]), np.array([5.0, 50.0]), np.array([0.5, -1.0]))
    with torch.no_grad():
        fast = compiled.routed([2, 0], x, c, positions, guards[0])
        reference = traced.routed([2, 0], x, c, positions, guards[1])
    assert compiled.build_seconds is not None  # the compiled library really ran
    torch.testing.assert_close(fast, reference, rtol=1e-6, atol=1e-9)
    assert int(guards[0].nonfinite_outputs) == int(guards[1].nonfinite_outputs)


def test_acos_and_asin_hold_at_the_edge_of_their_domain_on_both_paths():
    # theta^2 from an observed cos(theta), as Operon fits it: a weight a hair above 1 on the input.
    # Unclamped, the law is NaN at cos(theta) = 1 (upright) and the guard would answer its fallback.
    law = Expression((("mul",), ("acos",), ("mul",), ("const", 1.00002), ("var", 0),
                      ("acos",), ("mul",), ("const", 1.00002), ("var", 0)), 3)
    edge = Expression((("asin",), ("mul",), ("const", -1.00002), ("var", 1)), 3)
    members = [[law, edge]] * 3
    x = torch.tensor([[1.0, 1.0, 0.0], [-1.0, -1.0, 0.0], [0.5, 0.0, 0.0]], dtype=torch.float64)
    expected = torch.tensor([[0.0, -np.pi / 2], [np.pi**2, np.pi / 2],
                             [np.arccos(0.500010) ** 2, 0.0]], dtype=torch.float64)
    for evaluator in (CompiledEvaluator(members), TracedEvaluator(members)):
        guard = OutputGuard(2, 10.0)
        guard.set_band(np.array([-20.0, -20.0]), np.array([20.0, 20.0]), np.array([7.0, 7.0]))
        with torch.no_grad():
            got = evaluator.routed([0], x, torch.tensor(evaluator.initial_constants, dtype=torch.float64),
                                   torch.zeros(3, dtype=torch.int64), guard)
        torch.testing.assert_close(got, expected, rtol=1e-9, atol=1e-12)
        assert int(guard.nonfinite_outputs) == 0


def test_the_compiled_path_serves_float32_and_leaves_gradients_to_torch():
    members = _members([[("mul",), ("const", 2.0), ("sin",), ("var", 0)], [("aq",), ("var", 1), ("var", 2)]] * 3)
    compiled = CompiledEvaluator(members)
    c = torch.tensor(compiled.initial_constants, dtype=torch.float64)
    x = torch.randn(100, 3)
    positions = torch.randint(3, (100,))
    with torch.no_grad():
        out = compiled.routed([0, 1, 2], x, c, positions)
    assert out.dtype == torch.float32
    torch.testing.assert_close(out, TracedEvaluator(members).routed([0, 1, 2], x, c, positions))
    x.requires_grad_(True)
    compiled.routed([0, 1, 2], x, c, positions).sum().backward()  # through the traced torch path
    torch.testing.assert_close(x.grad[:, 0], 2 * torch.cos(x.detach()[:, 0]))


@pytest.mark.skipif(not any(pathlib.Path(d, "libmvec.so").exists() for d in ("/usr/lib/x86_64-linux-gnu",
                                                                             "/lib/x86_64-linux-gnu")),
                    reason="glibc's vector math (libmvec) is not installed for the linker")
def test_the_vector_math_build_runs_libmvec_and_agrees_with_the_scalar_build(monkeypatch):
    from mbrl_symbolic.evaluation import c_build

    # Laws of ten libm functions, the hinges and acos's clamped edge, on rows with NaN, inf and tails.
    trees = [[("aq",), ("sin",), ("var", 0), ("cos",), ("mul",), ("const", 1.3), ("var", 1)],
             [("add",), ("exp",), ("var", 2), ("log",), ("var", 1)],
             [("fmin",), ("tanh",), ("var", 0), ("fmax",), ("acos",), ("var", 1), ("atan",), ("var", 2)],
             [("pow",), ("var", 0), ("sub",), ("cbrt",), ("var", 1), ("log1p",), ("var", 2)]]
    members = _members(trees * 3, n_outputs=4)
    x = torch.cat([torch.randn(997, 3, dtype=torch.float64) * 3,
                   torch.tensor([[np.nan, 0.0, 710.0], [np.inf, -1.0, -np.inf], [1e30, 1.0, -1.0]], dtype=torch.float64)])
    positions = torch.randint(3, (len(x),), generator=torch.Generator().manual_seed(0))
    shipped = c_build.BUILDS
    for dtype, rtol in ((torch.float64, 1e-12), (torch.float32, 1e-5)):
        results = []
        for builds in (shipped, shipped[1:]):
            monkeypatch.setattr(c_build, "BUILDS", builds)
            evaluator, guard = CompiledEvaluator(members), OutputGuard(4, 10.0)
            guard.set_band(np.full(4, -1e6), np.full(4, 1e6), np.zeros(4))
            with torch.no_grad():
                c = torch.tensor(evaluator.initial_constants, dtype=torch.float64)
                out = evaluator.routed([2, 0, 1], x.to(dtype), c, positions, guard)
            library = evaluator._lib.cached.read_bytes()
            results.append((out, int(guard.nonfinite_outputs), library))
        (vector, vector_bad, vector_lib), (scalar, scalar_bad, scalar_lib) = results
        # The SIMD variants really are linked, only there, and float rows get float's (sinf's).
        assert b"_ZGV" in vector_lib and b"v_sinf" in vector_lib and b"_ZGV" not in scalar_lib
        assert out.dtype == dtype
        torch.testing.assert_close(vector, scalar, rtol=rtol, atol=rtol)
        assert vector_bad == scalar_bad > 0


def test_threads_split_a_large_batch_into_chunks_with_the_same_rows_and_counts(monkeypatch):
    from mbrl_symbolic.evaluation import compiled as module

    members = _members([[("mul",), ("const", 2.0), ("sin",), ("var", 0)], [("log",), ("var", 1)]] * 3)
    x = torch.randn(3 * 2048 + 5, 3, dtype=torch.float64)  # log of a negative input: NaN, counted
    positions = torch.randint(3, (len(x),), generator=torch.Generator().manual_seed(0))
    calls = []
    submit = concurrent.futures.ThreadPoolExecutor.submit
    monkeypatch.setattr(concurrent.futures.ThreadPoolExecutor, "submit",
                        lambda pool, fn, *args: calls.append(args) or submit(pool, fn, *args))
    out, counts = [], []
    for threads in (1, 3):
        evaluator, guard = module.CompiledEvaluator(members, threads=threads), OutputGuard(2, 10.0)
        guard.set_band(np.array([-5.0, -5.0]), np.array([5.0, 5.0]), np.array([0.0, 0.5]))
        c = torch.tensor(evaluator.initial_constants, dtype=torch.float64)
        with torch.no_grad():
            out.append(evaluator.routed([2, 0, 1], x, c, positions, guard))
        counts.append(int(guard.nonfinite_outputs))
    assert calls == [(2049, 4099), (4099, 6149)] and evaluator.build_seconds is not None  # this thread and two
    torch.testing.assert_close(out[0], out[1], rtol=0, atol=0)
    assert counts[0] == counts[1] == int((x[:, 1] < 0).sum())
    with pytest.raises(ValueError, match="threads must be at least 1"):
        module.CompiledEvaluator(members, threads=0)


def test_without_a_c_compiler_the_torch_path_serves(monkeypatch, caplog, tmp_path):
    caplog.set_level("INFO")
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))  # a folder with no cc, gcc or clang
    monkeypatch.setattr(CompiledEvaluator, "_unavailable_logged", False)
    members = _members([[("mul",), ("const", 3.0), ("var", 0)]] * 6)
    evaluator = CompiledEvaluator(members)
    x, positions = torch.randn(10, 3), torch.zeros(10, dtype=torch.int64)
    with torch.no_grad():
        out = evaluator.routed([0], x, torch.tensor(evaluator.initial_constants, dtype=torch.float64), positions)
    torch.testing.assert_close(out, 3 * x[:, :1].expand(10, 2))
    assert evaluator.build_seconds is None and "no C compiler found" in caplog.text


def test_the_gather_that_serves_other_devices_routes_each_row_to_its_member():
    """The accelerators' path (every member on every row, one gather), run on the CPU: its values
    and gradients against each row through its own member; on a non-CPU device routed takes it."""
    members = _members([[("mul",), ("const", 2.0), ("sin",), ("var", 0)], [("add",), ("var", 1), ("const", -1.0)],
                        [("aq",), ("var", 2), ("var", 0)], [("mul",), ("const", 0.5), ("exp",), ("var", 1)],
                        [("sub",), ("var", 0), ("mul",), ("const", 3.0), ("var", 2)], [("log",), ("var", 1)]])
    evaluator = TracedEvaluator(members)
    x = torch.randn(64, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    routes = [2, 0, 1, 0]  # a member may serve two routes
    positions = torch.randint(len(routes), (64,), generator=torch.Generator().manual_seed(1))
    c = torch.tensor(evaluator.initial_constants, dtype=torch.float64, requires_grad=True)
    expected = torch.cat([evaluator.member(routes[k], x[i:i + 1], c) for i, k in enumerate(positions.tolist())])
    assert {routes[k] for k in positions.tolist()} == {0, 1, 2}
    assert torch.isnan(expected).any()  # log of a negative input: NaN goes through the gather as a value
    gathered = evaluator.routed_by_gather(routes, x, c, positions)
    torch.testing.assert_close(gathered, expected, rtol=0, atol=0, equal_nan=True)
    torch.testing.assert_close(evaluator.routed_by_rows(routes, x, c, positions), expected, rtol=0, atol=0,
                               equal_nan=True)
    finite = torch.isfinite(expected)
    grad_gathered, = torch.autograd.grad(gathered[finite].sum(), c)
    grad_expected, = torch.autograd.grad(expected[finite].sum(), c)
    torch.testing.assert_close(grad_gathered, grad_expected, rtol=1e-12, atol=0)
    # routed picks the gather off the CPU: the meta device has shapes but no values, so the rows
    # path (which reads the positions on the host) could not run there.
    meta = evaluator.routed(routes, x.to("meta"), c.detach().to("meta"), positions.to("meta"))
    assert meta.shape == (64, 2) and meta.device.type == "meta"


def test_the_flat_constant_vector_is_laid_out_member_by_member_and_output_by_output():
    a = Expression((("add",), ("const", 1.0), ("mul",), ("const", 2.0), ("var", 0)), 1)
    b = Expression((("var", 0),), 1)
    c = Expression((("const", 3.0),), 1)
    members = [[a, b], [c, a]]
    assert constant_offsets(members) == [[0, 2], [2, 3]]
    assert flat_constants(members) == [1.0, 2.0, 3.0, 1.0, 2.0]
    moved = members_with_constants(members, [10.0, 20.0, 30.0, 40.0, 50.0])
    assert [[e.constants for e in row] for row in moved] == [[[10.0, 20.0], []], [[30.0], [40.0, 50.0]]]
    assert moved[1][1].nodes[2] == ("mul",)  # the structure stays
    with pytest.raises(ValueError, match="4 values for 5 constants"):
        members_with_constants(members, [1.0] * 4)
