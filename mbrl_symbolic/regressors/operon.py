"""Operon through ``pyoperon``: a search whose budget follows the data, which stops when held-out
rows stop improving, and which picks one expression from its Pareto front of accuracy and size."""
import math
import re
import time
from typing import Any, Dict, List, Optional, Tuple

import numpy as np
import pyoperon.sklearn

from mbrl_symbolic.checks import ConfigError, check_number
from mbrl_symbolic.expression import ARITY, Expression, ExpressionError, Node
from mbrl_symbolic.front import FrontEntry, select_from_front

from .base import symbol_list

# Operon's symbol names for `allowed_symbols`: its operators that have a torch translation.
SYMBOLS = frozenset(set(ARITY) - {"var", "const", "neg"} | {"constant", "variable"})
# pyoperon 0.6.2 names its min and max node types the other way round: NodeType.Fmin evaluates
# (and prints as) the maximum. Node types are read by what Operon computes for them.
_COMPUTES = {"fmin": "fmax", "fmax": "fmin"}
# One Operon evaluation costs about as much as evaluating this many extra rows (measured on 2
# cores: 2.6 us + 0.0185 us per row and evaluation), so `row_evaluations / (rows + 140)` keeps a
# fit's wall time about the same for any number of rows.
OVERHEAD_ROWS = 140


class OperonRegressor:
    """Operon's genetic-programming search, configured like ``pyoperon.sklearn.SymbolicRegressor``,
    with a budget, early stopping and model selection made for world models.

    The search runs in ``chunks`` warm-started pieces. After each piece the expressions of Operon's
    current Pareto front (with ``objectives: [r2, length]``; a single best model otherwise) are
    scored on the held-out rows passed as ``eval_set`` (with fewer than 3, the fit has none and
    runs its whole budget). The search stops when ``patience`` pieces
    in a row improved the front's lowest held-out error by less than 1 % while its held-out R2 is
    at least ``retry_r2``, when that error is zero to round-off, or when the budget is spent. A
    fit whose held-out R2 is below ``retry_r2`` is not stopped early: it runs its budget and then
    searches on while it improves (``patience``), up to ``retry_factor`` times the budget.
    ``max_time`` bounds the whole fit.

    After :meth:`fit`: ``front_`` (every front expression over the columns of ``X`` with its
    held-out squared errors and Operon's BIC and MDL, smallest first), ``expression_`` (the one
    with the lowest held-out error, or the lowest BIC without held-out rows; the ensemble chooses
    from ``front_`` itself, see ``dynamics_model.selection.rule``) and ``stats_`` (evaluations,
    pieces, held-out error, and ``time_bound``: whether ``max_time`` stopped the search).

    Args:
        row_evaluations (float, optional): the budget of one fit, the one knob to change: in row
            evaluations, a count that means the same on every machine. The fit gets
            ``row_evaluations / (rows + 140)`` evaluations (140 rows: Operon's cost per evaluation
            beyond the rows), so its wall time stays about the same for any number of rows; at
            most ``max_evaluations``. ``None``: ``max_evaluations``.
        max_evaluations (int): the most evaluations of one fit (before a retry).
        chunks (int): pieces the budget is searched in.
        patience (int): pieces without held-out improvement before a good fit stops.
        retry_r2 (float): held-out R2 below which a fit is not stopped early and may be extended.
        retry_factor (float): the most the budget is extended by, as a factor.
        max_time (int, optional): seconds for the whole fit: a safety net that makes the result
            depend on the machine's speed (the round's ``budget.fit_time_limit`` sets it).
        generations (int, in ``operon``): the most generations of the whole fit, all pieces
            together. Pieces are whole generations (sized from Operon's evaluation counts), so the
            same ``random_state`` gives the same result with any ``n_threads``.
        random_state (int, optional): seeds the search.
        **operon: any other ``pyoperon.sklearn.SymbolicRegressor`` parameter (``allowed_symbols``,
            ``population_size``, ``objectives``, ``max_length``, ``optimizer_iterations``,
            ``n_threads``...).
    """

    def __init__(self, row_evaluations: Optional[float] = 2e8, max_evaluations: int = 1_000_000, chunks: int = 8,
                 patience: int = 1, retry_r2: float = 0.999, retry_factor: float = 2.0, max_time: Optional[int] = None,
                 random_state: Optional[int] = None, **operon: Any):
        self.row_evaluations = row_evaluations
        self.max_evaluations = max_evaluations
        self.chunks = chunks
        self.patience = patience
        self.retry_r2 = retry_r2
        self.retry_factor = retry_factor
        self.max_time = max_time
        self.random_state = random_state
        self.operon = operon

    def check_params(self) -> None:
        """Raises :class:`ConfigError` for unknown symbols or keys and for budgets that cannot work."""
        symbols = symbol_list(self.operon.get("allowed_symbols"))
        unknown = [s for s in symbols if s not in SYMBOLS]
        if unknown:
            raise ConfigError(
                f"dynamics_model.regressor.allowed_symbols: unknown symbol(s) {', '.join(map(repr, unknown))}; "
                f"valid symbols: {', '.join(sorted(SYMBOLS))}.")
        for key in ("warm_start", "model_selection_criterion"):
            if key in self.operon:
                raise ConfigError(f"dynamics_model.regressor.{key} is set by OperonRegressor itself; remove it "
                                  "(see dynamics_model.selection.rule and dynamics_model.regressor.chunks).")
        try:
            pyoperon.sklearn.SymbolicRegressor(**self.operon)
        except TypeError as e:
            raise ConfigError(f"dynamics_model.regressor: {e}") from e
        for key, value, low in (("population_size", self.operon.get("population_size"), 1),
                                ("generations", self.operon.get("generations"), 1),
                                ("n_threads", self.operon.get("n_threads"), 1),
                                ("optimizer_iterations", self.operon.get("optimizer_iterations"), 0),
                                ("max_evaluations", self.max_evaluations, 1), ("chunks", self.chunks, 1),
                                ("patience", self.patience, 1), ("max_time", self.max_time, 0)):
            check_number(f"dynamics_model.regressor.{key}", value, low=low, integer=True, optional=True)
        check_number("dynamics_model.regressor.row_evaluations", self.row_evaluations, low=0, strict=True, optional=True)
        check_number("dynamics_model.regressor.retry_r2", self.retry_r2, high=1)
        check_number("dynamics_model.regressor.retry_factor", self.retry_factor, low=1)

    def budget(self, rows: int) -> int:
        """The evaluations of one fit on ``rows`` rows, before any retry."""
        if self.row_evaluations is None:
            return self.max_evaluations
        return max(1, min(self.max_evaluations, int(self.row_evaluations / (rows + OVERHEAD_ROWS))))

    def fit(self, X: np.ndarray, y: np.ndarray,
            eval_set: Optional[Tuple[np.ndarray, np.ndarray]] = None) -> "OperonRegressor":
        self.check_params()
        X, y = np.asarray(X, dtype=np.float64), np.asarray(y, dtype=np.float64)
        held_out = eval_set is not None and len(eval_set[1]) >= 3  # fewer rows say nothing about a fit
        budget = self.budget(len(X))
        piece = max(1, math.ceil(budget / self.chunks))
        # Pieces are whole generations: a warm-started search stopped at an evaluation count with
        # several threads ends mid-generation at a timing-dependent point, so the same seed would
        # give other equations. Evaluations are counted from Operon's statistics afterwards.
        operon = {k: v for k, v in self.operon.items() if k != "generations"}
        search = pyoperon.sklearn.SymbolicRegressor(**operon, max_evaluations=2**53, warm_start=True)
        population, iterations = search.population_size, search.optimizer_iterations
        generations_left = self.operon.get("generations", search.generations)
        per_generation = population * (4 + iterations if iterations else 1)  # measured from the first piece on
        start, limit, spent, pieces, stale = time.perf_counter(), budget, 0, 0, 0
        best_error, kept, out_of_time = math.inf, None, False
        while spent < limit and generations_left > 0:
            if self.max_time is not None:
                left = self.max_time - (time.perf_counter() - start)
                if pieces and left < 1:
                    out_of_time = True
                    break
                search.set_params(max_time=max(1, int(left)))
            seed = None if self.random_state is None else (self.random_state + pieces) % 2**63
            generations = max(1, min(generations_left, round(min(piece, limit - spent) / per_generation)))
            search.set_params(random_state=seed, generations=generations)
            search.fit(X, y)
            stats = search.stats_
            used = stats["generations"] * population + stats["residual_evaluations"] + stats["jacobian_evaluations"]
            spent, pieces, generations_left = spent + used, pieces + 1, generations_left - generations
            per_generation = max(1.0, used / max(1, stats["generations"]))
            front, trees = self._front(search, eval_set if held_out else None)
            chosen = select_from_front(front, "best" if held_out else "bic")
            if not held_out:
                kept = (front, trees, chosen)
                continue
            error = front[chosen].error / max(float(np.var(eval_set[1])), 1e-300)
            stale = 0 if error < best_error * 0.99 else stale + 1
            if error <= best_error:  # the front of the best piece is the result, not the last one's
                kept = (front, trees, chosen)
            best_error = min(best_error, error)
            poor = 1 - best_error < self.retry_r2
            # A poor fit runs its whole budget, and beyond it only while it improves: on noisy
            # data the held-out R2 stays below retry_r2 whatever the search does.
            if best_error <= 1e-14 or (stale >= self.patience and (not poor or spent > budget)):
                break
            if poor and spent >= limit == budget:  # a poor fit searches on, up to retry_factor x the budget
                limit = int(budget * self.retry_factor)
        front, trees, chosen = kept
        self._search, self.model_ = search, trees[chosen]
        self.expression_ = front[chosen].expression
        self.front_ = sorted(front, key=lambda e: (e.size, e.error))
        seconds = time.perf_counter() - start
        self.stats_ = {"evaluations": spent, "pieces": pieces, "budget": budget,
                       "heldout_nmse": best_error if held_out else None, "seconds": seconds,
                       "time_bound": out_of_time or (self.max_time is not None and seconds >= self.max_time)}
        return self

    def predict(self, X: np.ndarray) -> np.ndarray:
        return self._search.evaluate_model(self.model_, np.asarray(X, dtype=np.float64)).astype(np.float64)

    @staticmethod
    def _front(search, eval_set) -> Tuple[List[FrontEntry], list]:
        entries, trees = [], []
        for model in search.pareto_front_:
            expression = tree_expression(model["tree"], search.variables_, search.n_features_in_)
            criteria = {"bic": model["bayesian_information_criterion"], "mdl": model["minimum_description_length"]}
            if eval_set is None:
                entries.append(FrontEntry(expression, len(expression.nodes), criteria=criteria))
            else:
                predicted = search.evaluate_model(model["tree"], eval_set[0]).astype(np.float64)
                entries.append(FrontEntry.scored(expression, len(expression.nodes), (predicted - eval_set[1]) ** 2,
                                                 criteria))
            trees.append(model["tree"])
        return entries, trees


def tree_expression(tree, variables: Dict[int, str], n_inputs: int) -> Expression:
    """Converts an Operon tree (postfix nodes, the first child just left of its parent, weighted
    variable leaves) into a prefix :class:`Expression`. ``variables`` maps a variable's hash to
    its dataset name, ``X1`` for column 0 and so on, as ``SymbolicRegressor.variables_`` does."""
    nodes = list(tree.Nodes)
    column = {h: int(re.fullmatch(r"X(\d+)", name).group(1)) - 1 for h, name in variables.items()}

    def convert(i: int) -> List[Node]:
        node = nodes[i]
        name = node.Type.name.lower()
        name = _COMPUTES.get(name, name)
        if name == "variable":
            leaf: List[Node] = [("var", column[node.HashValue])]
            return leaf if node.Value == 1.0 else [("mul",), ("const", float(node.Value))] + leaf
        if name == "constant":
            return [("const", float(node.Value))]
        if name not in ARITY:
            raise ExpressionError(f"Operon node type {node.Type} has no torch translation")
        children, j = [], i - 1
        for _ in range(node.Arity):
            children.append(convert(j))
            j -= nodes[j].Length + 1
        if ARITY[name] == 1:
            return [(name,)] + children[0]
        if len(children) == 1:  # Operon's one-child forms: -a and 1/a
            return {"sub": [("neg",)], "div": [("div",), ("const", 1.0)]}.get(name, []) + children[0]
        out = children[0]
        for child in children[1:]:  # n-ary nodes fold left: ((a op b) op c)
            out = [(name,)] + out + child
        return out

    return Expression(tuple(convert(len(nodes) - 1)), n_inputs)
