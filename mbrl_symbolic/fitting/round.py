"""One training round as a plain function: each member's rows in, ``[member][output]`` expressions out.

A round runs one fit per (member, output) (:func:`~mbrl_symbolic.fitting.output.fit_output`), with
held-out rows for early stopping, model selection and the reuse of the previous round's laws: the
shell of the data (:func:`shell_split`), which no member's search sees, or the member's out-of-bag
rows (rows other members drew and this one did not); then, with ``pool``, each member chooses
among all members' candidates (:mod:`.pooling`). With ``shared_searches`` a few searches per
output on all members' rows replace the members' own, and every member chooses among their
candidates the same way. A probabilistic model's noise models are fitted last, on the residuals
of the final laws. The fits run on a backend (:mod:`mbrl_symbolic.backends`) and are seeded from
``(seed, member, output, round_index)``; rows with NaN or inf are dropped and counted; an optional
time limit bounds the whole round; a progress bar shows it on a terminal.
"""
import functools
import logging
import math
import sys
import time
from dataclasses import dataclass, replace
from typing import Any, Callable, List, Optional, Sequence, Set, Tuple

import numpy as np
import tqdm

from mbrl_symbolic.algebra import size
from mbrl_symbolic.backends import Backend, FitJob, SerialBackend
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.front import FrontEntry

from . import multistep
from .output import (FitSettings, OutputFit, Rows, fit_noise_model, fit_output, mse, refit_constants, reuse,
                     undescribed_fraction, whole_seconds, with_refit)
from .pooling import pool_output

Previous = Tuple[List[List[Expression]], List[List[float]]]

log = logging.getLogger(__name__)


@dataclass
class RoundResult:
    """What a training round produced.

    Attributes:
        members: ``members[m][o]``, the expression of output ``o`` of member ``m``.
        fronts: ``fronts[m][o]``, the candidates that expression was chosen from, smallest first:
            each a :class:`FrontEntry` over the raw inputs, held-out errors in the target's units.
        errors: ``errors[m][o]``, the expression's held-out mean squared error in the round it was
            searched (a law kept by reuse carries it on; NaN: unknown): what the next round's reuse
            compares against.
        reused: ``reused[m][o]``, whether the previous round's expression was kept.
        fit_seconds: ``fit_seconds[m][o]``, each fit's wall-clock seconds.
        logvars: ``logvars[m][o]``, the noise model's log-variance expression (empty for a
            deterministic model).
        inside, beyond: ``[m][o]``, the chosen law's mean squared error on unseen rows among the
            fitted ones (out of bag) and on the rows beyond them (the shell; NaN unless
            ``holdout`` is ``shell``), before its constants saw the shell; a reward over the next
            observation's, on the next observation the member's laws predict.
        reward_laws: with ``settings.reward_over_next_state``, per member, the reward law over
            ``[inputs, next observation]`` (inputs (D + obs)) that ``members[m][-1]`` composes with
            the member's dynamics laws; empty otherwise.
        target_low, target_high, target_mean: per output (shape (out,)), over every member's
            finite rows.
        rows: finite training rows per member.
        dropped_rows: rows with NaN or inf, all members together.
        time_bound_fits: fits that the round's time limit stopped.
        wall_s: the round's wall-clock seconds.
    """

    members: List[List[Expression]]
    fronts: List[List[List[FrontEntry]]]
    errors: List[List[float]]
    reused: List[List[bool]]
    fit_seconds: List[List[float]]
    logvars: List[List[Expression]]
    inside: List[List[float]]
    beyond: List[List[float]]
    target_low: np.ndarray
    target_high: np.ndarray
    target_mean: np.ndarray
    rows: List[int]
    dropped_rows: int
    time_bound_fits: int
    wall_s: float
    reward_laws: List[Expression]


def canonical_rows(x: np.ndarray, y: np.ndarray) -> Rows:
    """A member's bootstrap multiset in sorted order, with repetitions of whole epochs divided out,
    so that the rows a round fits on do not depend on batch size or epoch count."""
    rows, counts = np.unique(np.concatenate([x, y], axis=1), axis=0, return_counts=True)
    counts = counts // np.gcd.reduce(counts)
    rows = np.repeat(rows, counts, axis=0)
    return rows[:, : x.shape[1]], rows[:, x.shape[1]:]


def out_of_bag(data: Sequence[Rows]) -> List[Rows]:
    """Per member, the rows of the other members' samples that its own sample lacks."""
    rows = [np.ascontiguousarray(np.concatenate([x, y], axis=1)) for x, y in data]
    union = np.unique(np.concatenate(rows), axis=0)
    width = data[0][0].shape[1]
    out = []
    for own in rows:
        seen = {r.tobytes() for r in own}
        extra = union[[r.tobytes() not in seen for r in union]]
        out.append((extra[:, :width], extra[:, width:]))
    return out


def shell_split(data: Sequence[Rows], fraction: float, inputs: Optional[int] = None
                ) -> Optional[Tuple[List[Rows], Rows]]:
    """Holds out the rows beyond the others: the ``fraction`` of the members' distinct rows whose
    first ``inputs`` inputs (all with None) lie farthest from their mean, in standard deviations
    per input (Euclidean). Planners and new initial conditions take a model there first, so a law
    chosen on these rows has to hold beyond the ones it was fitted on.

    Returns:
        per member, its rows without the shell's; and the shell's rows, or None when the shell or
        what is left of the data would have fewer than 3 distinct rows.
    """
    width = data[0][0].shape[1]
    rows = [np.ascontiguousarray(np.concatenate([x, y], axis=1)) for x, y in data]
    union = np.unique(np.concatenate(rows), axis=0)
    n_shell = int(fraction * len(union))
    if n_shell < 3 or len(union) - n_shell < 3:
        return None
    z = union[:, :width][:, :inputs]
    std = z.std(axis=0)
    distance = np.linalg.norm((z - z.mean(axis=0)) / np.where(std > 1e-12, std, 1.0), axis=1)
    shell = union[np.argsort(-distance, kind="stable")[:n_shell]]
    keys = {r.tobytes() for r in shell}
    inner = []
    for own in rows:
        kept = own[[r.tobytes() not in keys for r in own]]
        inner.append((kept[:, :width], kept[:, width:]))
    return inner, (shell[:, :width], shell[:, width:])


def next_state_rows(x: np.ndarray, y: np.ndarray, delta: Sequence[bool]) -> np.ndarray:
    """Inputs ``x`` (N, D) whose first columns are the observation, with the next observation
    after them, from the observation targets ``y[:, :obs]`` (changes where ``delta``): (N, D + obs)."""
    n = len(delta)
    return np.concatenate([x, np.where(np.asarray(delta), x[:, :n] + y[:, :n], y[:, :n])], axis=1)


def compose_reward(law: Expression, dynamics: Sequence[Expression], delta: Sequence[bool]) -> Expression:
    """A reward ``law`` over ``[inputs (D), next observation (obs)]`` as an expression over the
    inputs, with each next-observation input replaced by its observation output's expression
    (plus the observation where the output is a change); an expression over the inputs alone
    is returned over them unchanged."""
    width = dynamics[0].n_inputs
    if law.n_inputs not in (width, width + len(dynamics)) or len(delta) != len(dynamics):
        raise ValueError(f"a reward law over {law.n_inputs} inputs cannot take {len(dynamics)} next-observation "
                         f"laws over {width} inputs ({len(delta)} delta flags): it needs {width} or "
                         f"{width + len(dynamics)} inputs and one flag per law")
    inputs = [Expression((("var", j),), width) for j in range(width)]
    following = [Expression((("add",), ("var", j)) + e.nodes, width) if d else e
                 for j, (e, d) in enumerate(zip(dynamics, delta))]
    return law.substitute_inputs(inputs + following) if law.n_inputs > width else law


def fit_seed(seed: int, member: int, output: int, round_index: int) -> int:
    return int(np.random.SeedSequence([seed, member, output, round_index]).generate_state(1)[0])


def keep(previous: Tuple[Expression, float], rows: Rows, inside: Rows, beyond: Rows, tolerance: float,
         min_r2: Optional[float] = None) -> Optional[OutputFit]:
    """The previous round's law where :func:`~mbrl_symbolic.fitting.output.reuse` keeps it on the
    shell ``beyond`` the member's ``rows``, with its errors inside and beyond; else None."""
    fit = reuse(previous[0], previous[1], rows[0], rows[1], beyond, tolerance, min_r2)
    if fit is not None:
        fit.inside, fit.beyond = mse(fit.expression, inside), fit.error
    return fit


def run_jobs(specs: Sequence[Tuple[str, Callable[[Optional[int]], tuple]]], function: Callable[..., Any],
             backend: Backend, seconds: Optional[float], deadline: Optional[float], desc: str,
             progress: Optional[bool]) -> List[Any]:
    """``function(*arguments(max_time))`` for each ``(name, arguments)`` of ``specs``, on
    ``backend``, in order. A sequential backend gives each job what is left until ``deadline``
    shared among the jobs left; a parallel one gives each a fixed share of ``seconds``
    (``n_jobs`` at a time); None: no time limit."""
    def job(i: int, max_time: Optional[int]) -> FitJob:
        return FitJob(specs[i][0], function, specs[i][1](max_time))

    with tqdm.tqdm(total=len(specs), desc=desc, unit="fit", leave=False,
                   disable=(not sys.stderr.isatty()) if progress is None else not progress) as bar:
        if backend.sequential:  # built one at a time, so each sees the time left
            results = []
            for i, (name, _) in enumerate(specs):
                bar.set_postfix_str(name)
                max_time = None if deadline is None else whole_seconds((deadline - time.perf_counter()) / (len(specs) - i))
                results.extend(backend.map([job(i, max_time)]))
                bar.update()
            return results
        share = None if seconds is None else whole_seconds(min(seconds, seconds * backend.n_jobs / max(1, len(specs))))
        return backend.map([job(i, share) for i in range(len(specs))], done=lambda i: bar.update())


def fit_round(data: Sequence[Rows], settings: FitSettings, *, seed: int, round_index: int,
              time_limit: Optional[float] = None, previous: Optional[Previous] = None,
              backend: Optional[Backend] = None, names: Optional[Sequence[str]] = None,
              progress: Optional[bool] = None) -> RoundResult:
    """Fits every output of every member: one search per member on its own rows, or
    (``settings.shared_searches``) a few per output on all members' rows that every member chooses
    among and refits on its own.

    Args:
        data: per member, inputs (N_m, D) and targets (N_m, out); rows may hold NaN or inf.
        settings: how each output is fitted (:class:`~mbrl_symbolic.fitting.output.FitSettings`).
        seed, round_index: fit (member, output) of round ``round_index`` is seeded from
            ``(seed, member, output, round_index)`` (shared search ``k`` as member
            ``members + 1 + k``), so the result does not depend on the backend.
        time_limit: wall-clock seconds for the whole round, or None. With a sequential backend
            (:attr:`~mbrl_symbolic.backends.Backend.sequential`) each fit's ``max_time`` is what is
            left of the round shared among the fits left; with a parallel one, the round's share
            of each fit is fixed up front (``n_jobs`` fits at a time). Whole seconds, at least 1
            (:func:`~mbrl_symbolic.fitting.output.whole_seconds`), so a round of many fits may
            overrun a tiny limit; never above the regressor's own ``max_time``.
        previous: the previous round's ``(expressions, held-out errors)``, each ``[member][output]``,
            for ``settings.reuse_tolerance``; with ``settings.reward_over_next_state``, the
            reward's is its law over the inputs and the next observation (``reward_laws``; a
            composed one is searched anew).
        backend: where the fits run (:mod:`mbrl_symbolic.backends`); serial by default.
        names: output names for the log and the progress bar.
        progress: a progress bar on the console; None shows it on an interactive terminal only.

    Raises:
        ValueError: when a member has no finite row.
        FitError: when a fit fails; nothing of the round is kept.
    """
    start = time.perf_counter()
    backend = backend or SerialBackend()
    n_members, n_outputs = len(data), data[0][1].shape[1]
    names = list(names or [f"output {o}" for o in range(n_outputs)])
    finite_data, dropped = [], 0
    for m, (x, y) in enumerate(data):
        finite = np.isfinite(x).all(axis=1) & np.isfinite(y).all(axis=1)
        dropped += int((~finite).sum())
        if not finite.any():
            raise ValueError(f"member {m} has no finite training transition: every row holds NaN or inf; "
                             "check the environment's observations and rewards.")
        finite_data.append((x[finite], y[finite]))
    # With the reward over the next observation, every row carries it after its inputs; the
    # reward's fits see all the columns, the observations' fits the inputs alone.
    width = finite_data[0][0].shape[1]
    reward = n_outputs - 1 if settings.reward_over_next_state else None
    if reward is not None and (len(settings.delta) != reward or width < reward):
        raise ValueError(f"reward_over_next_state needs the observation outputs first and the reward last, with a "
                         f"delta flag per observation output and the observation among the {width} inputs; got "
                         f"{n_outputs} outputs and {len(settings.delta)} flags")
    rows_data = finite_data if reward is None else [(next_state_rows(x, y, settings.delta), y) for x, y in finite_data]

    def cut(x: np.ndarray, o: int) -> np.ndarray:
        return x if o == reward else x[:, :width]

    output_settings = settings
    if reward is not None:  # the user's reward equations, over the inputs, read over the wider rows
        def wider(e: Optional[Expression]) -> Optional[Expression]:
            return None if e is None else Expression(e.nodes, width + reward)

        output_settings = replace(
            settings, known=tuple(wider(e) if o == reward else e for o, e in enumerate(settings.known)),
            seeds=tuple(tuple(map(wider, s)) if o == reward else s for o, s in enumerate(settings.seeds)))

    held_out = out_of_bag(rows_data)
    search_data, inside, shell = rows_data, held_out, None
    split = shell_split(rows_data, settings.shell_fraction,
                        width if settings.shell_inputs is None else settings.shell_inputs) \
        if settings.holdout == "shell" else None
    if split is not None:
        (search_data, shell), keys = split, {r.tobytes() for r in np.concatenate(split[1], axis=1)}
        inside = []
        for x_val, y_val in held_out:
            kept = [np.concatenate([a, b]).tobytes() not in keys for a, b in zip(x_val, y_val)]
            inside.append((x_val[kept], y_val[kept]))
    elif settings.holdout == "shell":
        log.info("too few distinct rows for a shell of %g of them: the search holds out out-of-bag rows",
                 settings.shell_fraction)
    known = [o < len(settings.known) and settings.known[o] is not None for o in range(n_outputs)]
    fixed = [k and not settings.refit_known for k in known]  # used as the user wrote them
    shared = settings.shared_searches if shell is not None else None
    if shared is not None:  # every distinct row of the members' samples, once
        union = np.unique(np.concatenate([np.concatenate(rows, axis=1) for rows in search_data]), axis=0)
        shared_rows = union[:, :search_data[0][0].shape[1]], union[:, search_data[0][0].shape[1]:]
    if settings.shared_searches is not None and shell is None:
        log.info("no held-out shell: each member searches its own rows instead of %d shared searches per output",
                 settings.shared_searches)
    n_fits = n_members * n_outputs
    fits: List[List[Optional[OutputFit]]] = [[None] * n_outputs for _ in range(n_members)]

    def before(m: int, o: int) -> Optional[Tuple[Expression, float]]:
        if previous is None or (o == reward and previous[0][m][o].n_inputs != width + reward):
            return None  # a reward composed with last round's dynamics laws (a loaded file): searched anew
        return previous[0][m][o], previous[1][m][o]

    def member_search(t: Optional[int], m: int, o: int) -> tuple:
        (x, y), (x_val, y_val) = search_data[m], inside[m]
        beyond = None if shell is None else (cut(shell[0], o), shell[1][:, o])
        return (cut(x, o), y[:, o], output_settings, fit_seed(seed, m, o, round_index), t, (cut(x_val, o), y_val[:, o]),
                before(m, o), o, beyond, symbols(m))

    def shared_search(t: Optional[int], k: int, o: int) -> tuple:
        return (cut(shared_rows[0], o), shared_rows[1][:, o], output_settings,
                fit_seed(seed, n_members + 1 + k, o, round_index), t, None, None, o, (cut(shell[0], o), shell[1][:, o]),
                symbols(k))

    def symbols(search: int) -> Optional[str]:
        sets = settings.operator_sets
        return sets[search % len(sets)] if sets else None

    def settled(m: int, o: int) -> Optional[OutputFit]:
        """With shared searches: a member's fit that needs no search (a known output, a kept law)."""
        (x, y), within = search_data[m], (cut(inside[m][0], o), inside[m][1][:, o])
        x, beyond = cut(x, o), (cut(shell[0], o), shell[1][:, o])
        if known[o]:
            return fit_output(x, y[:, o], output_settings, fit_seed(seed, m, o, round_index), None, within, None, o,
                              beyond)
        if before(m, o) is None or settings.reuse_tolerance is None:
            return None
        return keep(before(m, o), (x, y[:, o]), within, beyond, settings.reuse_tolerance, settings.reuse_min_r2)

    # The round's searches as (name, arguments once max_time is known); targets[i] is (member,
    # output) for a member's search and (-1, output) for a shared one.
    specs: List[Tuple[str, Callable[[Optional[int]], tuple]]] = []
    targets: List[Tuple[int, int]] = []
    for o in range(n_outputs):
        if shared is None:
            for m in range(n_members):
                specs.append((f"member {m} {names[o]}", functools.partial(member_search, m=m, o=o)))
                targets.append((m, o))
            continue
        for m in range(n_members):
            fits[m][o] = settled(m, o)
        if any(fit is None for fit in (row[o] for row in fits)):
            for k in range(shared):
                specs.append((f"shared search {k} {names[o]}", functools.partial(shared_search, k=k, o=o)))
                targets.append((-1, o))
            for m, row in enumerate(fits):  # to be chosen among the shared searches' candidates
                if row[o] is None:
                    row[o] = OutputFit(Expression.constant(0.0, cut(search_data[m][0], o).shape[1]), [], math.nan)
    deadline = None if time_limit is None else start + time_limit
    results = run_jobs(specs, fit_output, backend, time_limit, deadline, f"symbolic fit {round_index + 1}", progress)
    searched: List[List[OutputFit]] = [[] for _ in range(n_outputs)]
    for (m, o), fit in zip(targets, results):
        if m >= 0:
            fits[m][o] = fit
        else:
            searched[o].append(fit)
    # Laws whose constants the member's own rows have not all fitted yet: every law searched
    # without the shell, and every law taken from another member or from a shared search.
    refit = {(m, o) for m in range(n_members) for o in range(n_outputs) if shell is not None and not fixed[o]}
    if settings.pool or shared is not None:
        taken = 0
        for o in range(n_outputs):
            if known[o]:
                continue
            own = [(cut(x, o), y[:, o]) for x, y in rows_data]
            if shell is None:
                choose, within = [(cut(x, o), y[:, o]) for x, y in inside], [None] * n_members
            else:  # one object for all members, which pooling scores once
                choose = [(cut(shell[0], o), shell[1][:, o])] * n_members
                within = [(cut(x, o), y[:, o]) for x, y in inside]
            members = pool_output([row[o] for row in fits], own, choose, within, output_settings,
                                  fit_seed(seed, n_members, o, round_index), searched[o])
            refit.update((m, o) for m in members)
            taken += len(members)
            for m in members if searched[o] else ():  # the shared searches' time, spread over their members
                fits[m][o].seconds = sum(f.seconds for f in searched[o]) / len(members)
        if shared is None:
            log.info("pooled candidates: %d of %d fits chose another member's candidate", taken, n_fits)
        else:
            log.info("shared searches: %d per output on %d rows; %d of %d member fits chose among their candidates",
                     shared, len(shared_rows[1]), taken, n_fits)
    if reward is not None:  # what the planner gets: the reward of each member's own next observation
        for m, row in enumerate(fits):
            composed = compose_reward(row[reward].expression, [f.expression for f in row[:reward]], settings.delta)
            row[reward].inside = mse(composed, (inside[m][0][:, :width], inside[m][1][:, reward]))
            if shell is not None:
                row[reward].beyond = mse(composed, (shell[0][:, :width], shell[1][:, reward]))
    for m, o in sorted(refit):
        fit, (x, y) = fits[m][o], rows_data[m]
        refitted = refit_constants(fit.expression, cut(x, o), y[:, o])
        fit.front, fit.expression = with_refit(fit.front, fit.expression, refitted), refitted
    own_symbols = _symbol_set(settings.regressor.get("allowed_symbols", ""))
    searched = set().union(*(own_symbols if sets is None else _symbol_set(sets)
                             for sets in settings.operator_sets or (None,)))
    _log_undescribed(fits, rows_data, cut, names, hinges_searched=bool({"fmin", "fmax"} & searched))
    held_out = [(x[:, :width], y) for x, y in held_out]
    inside = [(x[:, :width], y) for x, y in inside]
    all_y = np.concatenate([y for _, y in finite_data])
    if settings.multistep_horizon > 1:
        _tune_multistep(fits, finite_data, held_out, fixed[:len(settings.delta)], settings,
                        fit_seed(seed, n_members, n_outputs, round_index))
    reward_laws: List[Expression] = []
    if reward is not None:
        for row in fits:
            fit, dynamics = row[reward], [f.expression for f in row[:reward]]
            reward_laws.append(fit.expression)
            fit.expression = compose_reward(fit.expression, dynamics, settings.delta)
            fit.front = [replace(e, expression=compose_reward(e.expression, dynamics, settings.delta))
                         for e in fit.front]
    if settings.noise_model is not None:
        # On the final expressions' residuals, so every law's noise is its own (after pooling,
        # refits and multi-step tuning), on rows that fitted none of its constants.
        noise_specs = [(f"member {m} {names[o]} noise", lambda t, m=m, o=o: (
            fits[m][o].expression, (inside[m][0], inside[m][1][:, o]), (finite_data[m][0], finite_data[m][1][:, o]),
            settings, fit_seed(seed, m, o, round_index), t)) for m in range(n_members) for o in range(n_outputs)]
        left = None if deadline is None else deadline - time.perf_counter()
        logvars = run_jobs(noise_specs, fit_noise_model, backend, left, deadline, f"noise models {round_index + 1}",
                           progress)
        for (m, o), logvar in zip([(m, o) for m in range(n_members) for o in range(n_outputs)], logvars):
            fits[m][o].logvar = logvar
    wall = time.perf_counter() - start
    time_bound = sum(f.time_bound for f in results)
    if dropped:
        log.warning("dropped %d training rows with NaN or inf (all members together)", dropped)
    if time_bound:
        log.warning("%d of %d searches stopped at their share of the %g s round time limit; their results depend "
                    "on this machine's speed", time_bound, len(results), time_limit)
    sizes = [int(np.median([size(fits[m][o].expression) for m in range(n_members)])) for o in range(n_outputs)]
    kept = [sum(fits[m][o].reused for m in range(n_members)) for o in range(n_outputs)]
    log.info("symbolic fit %d: %d members x %d outputs on %s rows (%s out of bag%s) in %.1f s; nodes per output "
             "(median over members): %s; kept from the last round (of %d members): %s", round_index + 1, n_members,
             n_outputs, "/".join(str(len(y)) for _, y in finite_data), "/".join(str(len(y)) for _, y in held_out),
             "" if shell is None else f", {len(shell[1])} in the held-out shell", wall, dict(zip(names, sizes)),
             n_members, dict(zip(names, kept)))
    if settings.operator_sets:
        extra = searched - own_symbols
        uses = [sum(any(n[0] in extra for n in fits[m][o].expression.nodes) for m in range(n_members))
                for o in range(n_outputs)]
        log.info("laws with %s (of %d members): %s", ",".join(sorted(extra)), n_members, dict(zip(names, uses)))
    variance = np.maximum(all_y.var(axis=0), 1e-300)
    within = [np.median([f[o].inside for f in fits]) / variance[o] for o in range(n_outputs)]
    if shell is None:
        log.info("held-out NMSE on out-of-bag rows (median over members; the rows beyond the fit are not held "
                 "out): %s", ", ".join(f"{names[o]} {within[o]:.2g}" for o in range(n_outputs)))
    else:
        log.info("held-out NMSE inside / beyond the fitted rows (median over members): %s", ", ".join(
            f"{names[o]} {within[o]:.2g} / {np.median([f[o].beyond for f in fits]) / variance[o]:.2g}"
            for o in range(n_outputs)))
    return RoundResult(members=[[f.expression for f in row] for row in fits],
                       fronts=[[f.front for f in row] for row in fits],
                       errors=[[f.reference if f.reused else f.error for f in row] for row in fits],
                       reused=[[f.reused for f in row] for row in fits],
                       fit_seconds=[[f.seconds for f in row] for row in fits],
                       logvars=[[f.logvar for f in row] for row in fits] if settings.noise_model else [],
                       reward_laws=reward_laws,
                       inside=[[f.inside for f in row] for row in fits],
                       beyond=[[f.beyond for f in row] for row in fits],
                       target_low=all_y.min(axis=0), target_high=all_y.max(axis=0), target_mean=all_y.mean(axis=0),
                       rows=[len(y) for _, y in finite_data], dropped_rows=dropped, time_bound_fits=time_bound,
                       wall_s=wall)


def _symbol_set(symbols: object) -> Set[str]:
    """The operator symbols of an ``allowed_symbols`` string."""
    return {s.strip() for s in str(symbols).split(",") if s.strip()}


def _log_undescribed(fits: List[List[OutputFit]], rows_data: Sequence[Rows],
                     cut: Callable[[np.ndarray, int], np.ndarray], names: Sequence[str], hinges_searched: bool) -> None:
    """Names the outputs whose laws leave rows they do not describe
    (:func:`~mbrl_symbolic.fitting.output.undescribed_fraction`): a kink that no law has, such as a
    joint limit or a contact, which ``selection.alternative_symbols`` lets the searches write down
    when the rows are among the ones they see (docs/results.md sections 25 and 26). Where the
    hinges are already searched (``hinges_searched``) the line says so instead of suggesting them."""
    found = []
    for o, name in enumerate(names):
        fractions = [undescribed_fraction(row[o].expression, cut(x, o), y[:, o])
                     for row, (x, y) in zip(fits, rows_data)]
        if any(fractions):
            found.append(f"{name} in {sum(f > 0 for f in fractions)} of {len(fits)} members "
                         f"({100 * max(fractions):.1f} % of rows)")
    if found:
        hint = ("fmin,fmax are searched and found none that holds" if hinges_searched
                else "selection.alternative_symbols=fmin,fmax searches for one")
        log.info("laws that leave rows they do not describe (a kink they lack, e.g. a joint limit or a contact; "
                 "%s): %s", hint, "; ".join(found))


def _tune_multistep(fits: List[List[OutputFit]], data: List[Rows], held_out: List[Rows], frozen: Sequence[bool],
                    settings: FitSettings, seed: int) -> None:
    """Each member's constants fine-tuned on open-loop windows (:mod:`.multistep`), in place: on
    the windows of the round's trajectories that end in the first two thirds of each (all
    members' rows together, since a bootstrap sample breaks the chains), with the one-step error
    on the member's own rows in the loss. Kept where the member rolls out better on the windows
    of the last thirds and no output's one-step error on its out-of-bag rows more than doubles."""
    start, delta, horizon = time.perf_counter(), settings.delta, settings.multistep_horizon
    width = data[0][0].shape[1]
    union = np.unique(np.concatenate([np.concatenate(rows, axis=1) for rows in data]), axis=0)
    tune, check = multistep.split_windows(union[:, :width], union[:, width:], delta, horizon,
                                          settings.multistep_windows, seed)
    if not len(tune[0]) or not len(check[0]):
        log.info("multi-step constants: not tuned, the trajectories hold %d tuning and %d checking windows of "
                 "%d steps (a trajectory needs about %d unbroken rows for both; MBRL-lib's validation split, "
                 "overrides.validation_ratio, takes rows out of them at random)", len(tune[0]), len(check[0]),
                 horizon, 3 * horizon)
        return
    kept, ratios = 0, []
    for m, row in enumerate(fits):
        current = [f.expression for f in row]
        tuned = multistep.fine_tune(current, tune, delta, settings.multistep_iterations, frozen, data[m])
        if all(a is b for a, b in zip(tuned, current)):
            continue
        before, after = multistep.rollout_error(current, check, delta), multistep.rollout_error(tuned, check, delta)
        x_val, y_val = held_out[m]

        def worse(o: int, fit: OutputFit, expr: Expression) -> bool:
            if expr is fit.expression or not len(y_val) or not math.isfinite(fit.error):
                return False
            return not mse(expr, (x_val, y_val[:, o])) <= 2 * fit.error + 1e-12 * float(np.var(y_val[:, o]))

        if after < before and not any(worse(o, f, e) for o, (f, e) in enumerate(zip(row, tuned))):
            kept += 1
            ratios.append(after / before if before > 0 else 1.0)
            # The held-out error stays the one-step error of the search (reuse compares one-step fits).
            for fit, expr in zip(row, tuned):
                fit.expression = expr
    change = f" (their checking windows' open-loop NMSE x{np.median(ratios):.2f}, median)" if ratios else ""
    log.info("multi-step constants: %d tuning and %d checking windows of %d steps; kept for %d of %d members%s, "
             "%.1f s", len(tune[0]), len(check[0]), horizon, kept, len(fits), change, time.perf_counter() - start)
