"""One training round as a plain function: each member's rows in, ``[member][output]`` expressions out.

A round runs one fit per (member, output) (:func:`~mbrl_symbolic.fitting.output.fit_output`), with
held-out rows for early stopping, model selection and the reuse of the previous round's laws: the
shell of the data (:func:`~mbrl_symbolic.fitting.rows.shell_split`), which no member's search sees,
or the member's out-of-bag rows; then, with ``pool``, each member chooses among all members'
candidates (:mod:`.pooling`). Where ``budget.max_searches`` binds, a few searches per output on all
members' rows replace the members' own, and every member chooses among their candidates the same
way. A model's correction of the final laws (its learned residuals) is fitted next, then a
probabilistic model's noise models, on what the final laws and their correction leave. The
fits run on a backend (:mod:`mbrl_symbolic.backends`) and are seeded from ``(seed, member, output,
round_index)``; rows with NaN or inf are dropped and counted; a wall-time safety net bounds the
whole round and says loudly when it fires.
"""
import functools
import logging
import math
import time
from dataclasses import replace
from typing import Callable, List, Optional, Sequence, Tuple

import numpy as np

from mbrl_symbolic.backends import Backend, SerialBackend
from mbrl_symbolic.expression import Expression

from .candidates import mse
from .jobs import Specs, fit_seed, run_jobs
from .output import OutputFit, fit_noise_model, fit_output, refit_law, reuse, with_refit
from .pooling import pool_output
from .result import Correction, RoundResult, log_round, warn_time_bound
from .rows import (Rows, compose_reward, finite_rows, next_state_rows, out_of_bag, shell_split, union_rows,
                   without_shell)
from .settings import FitSettings

Previous = Tuple[List[List[Expression]], List[List[float]]]
Correct = Callable[[List[List[Expression]]], Optional[Correction]]

log = logging.getLogger(__name__)


class _Round:
    """A round's rows and fits, built up by the steps :func:`fit_round` runs in turn."""

    def __init__(self, data: Sequence[Rows], settings: FitSettings, seed: int, round_index: int,
                 previous: Optional[Previous], names: Sequence[str]):
        self.seed, self.round_index, self.previous, self.names = seed, round_index, previous, list(names)
        self.finite, self.dropped = finite_rows(data)
        self.members, self.outputs = len(data), data[0][1].shape[1]
        self.width = self.finite[0][0].shape[1]
        # With the reward over the next observation, every row carries it after its inputs; the
        # reward's fits see all the columns, the observations' fits the inputs alone.
        self.reward = self.outputs - 1 if settings.reward_over_next else None
        if self.reward is not None and (len(settings.delta) != self.reward or self.width < self.reward):
            raise ValueError(f"reward_over_next_state needs the observation outputs first and the reward last, with "
                             f"a delta flag per observation output and the observation among the {self.width} "
                             f"inputs; got {self.outputs} outputs and {len(settings.delta)} flags")
        self.settings = settings if self.reward is None else settings.reward_over(self.reward, self.width + self.reward)
        self.rows = self.finite if self.reward is None else [
            (next_state_rows(x, y, settings.delta), y) for x, y in self.finite]
        self.known = [o < len(settings.known) and settings.known[o] is not None for o in range(self.outputs)]
        self.fits: List[List[Optional[OutputFit]]] = [[None] * self.outputs for _ in range(self.members)]
        self.searched: List[List[OutputFit]] = [[] for _ in range(self.outputs)]
        self.results: List[OutputFit] = []

    def cut(self, x: np.ndarray, o: int) -> np.ndarray:
        """Output ``o``'s input columns of rows ``x``."""
        return x if o == self.reward else x[:, :self.width]

    def column(self, rows: Rows, o: int) -> Rows:
        return self.cut(rows[0], o), rows[1][:, o]

    # ------------------------------------------------------------------ step 1: held-out rows
    def hold_out(self) -> None:
        """The rows each search sees, the out-of-bag rows inside them and the shell beyond them."""
        s = self.settings
        self.out_of_bag = out_of_bag(self.rows)
        self.search_rows, self.inside, self.shell = self.rows, self.out_of_bag, None
        split = shell_split(self.rows, s.shell_fraction, s.observations or self.width) if s.shell else None
        if split is not None:
            (self.search_rows, self.shell) = split
            self.inside = without_shell(self.out_of_bag, self.shell)
        elif s.shell:
            log.info("too few distinct rows for a shell of %g of them: the search holds out out-of-bag rows",
                     s.shell_fraction)
        shared = s.shared_searches(self.members, self.outputs)
        self.shared = shared if self.shell is not None else None
        if self.shared is not None:
            self.shared_rows = union_rows(self.search_rows)
        elif shared is not None:
            log.info("no held-out shell: each member searches its own rows instead of %d shared searches per output",
                     shared)

    # ------------------------------------------------------------------ step 2: searches
    def _before(self, m: int, o: int) -> Optional[Tuple[Expression, float]]:
        if self.previous is None or (o == self.reward and self.previous[0][m][o].n_inputs != self.width + self.reward):
            return None  # a reward composed with last round's dynamics laws (a loaded file): searched anew
        return self.previous[0][m][o], self.previous[1][m][o]

    def _symbols(self, search: int) -> Optional[str]:
        sets = self.settings.operator_sets()
        return sets[search % len(sets)] if sets else None

    def _beyond(self, o: int) -> Optional[Rows]:
        return None if self.shell is None else self.column(self.shell, o)

    def _member_search(self, t: Optional[int], m: int, o: int) -> tuple:
        return (*self.column(self.search_rows[m], o), self.settings, fit_seed(self.seed, m, o, self.round_index), t,
                self.column(self.inside[m], o), self._before(m, o), o, self._beyond(o), self._symbols(m))

    def _shared_search(self, t: Optional[int], k: int, o: int) -> tuple:
        seed = fit_seed(self.seed, self.members + 1 + k, o, self.round_index)
        return (*self.column(self.shared_rows, o), self.settings, seed, t, None, None, o, self._beyond(o),
                self._symbols(k))

    def _settled(self, m: int, o: int) -> Optional[OutputFit]:
        """With shared searches: a member's fit that needs no search (a known output, a kept law)."""
        x, t = self.column(self.search_rows[m], o)
        within, before, tolerance = self.column(self.inside[m], o), self._before(m, o), self.settings.reuse.tolerance
        if self.known[o]:
            return fit_output(x, t, self.settings, fit_seed(self.seed, m, o, self.round_index), None, within, None,
                              o, self._beyond(o))
        if before is None or tolerance is None:
            return None
        fit = reuse(before[0], before[1], x, t, self._beyond(o), tolerance)
        if fit is not None:
            fit.inside, fit.beyond = mse(fit.expression, within), fit.error
        return fit

    def plan(self) -> Specs:
        """The round's searches as (name, arguments once max_time is known); ``self.targets[i]``
        is (member, output) for a member's search and (-1, output) for a shared one."""
        specs: Specs = []
        self.targets: List[Tuple[int, int]] = []
        for o in range(self.outputs):
            if self.shared is None:
                for m in range(self.members):
                    specs.append((f"member {m} {self.names[o]}", functools.partial(self._member_search, m=m, o=o)))
                    self.targets.append((m, o))
                continue
            for m in range(self.members):
                self.fits[m][o] = self._settled(m, o)
            if any(row[o] is None for row in self.fits):
                for k in range(self.shared):
                    specs.append((f"shared search {k} {self.names[o]}", functools.partial(self._shared_search, k=k, o=o)))
                    self.targets.append((-1, o))
                for m, row in enumerate(self.fits):  # to be chosen among the shared searches' candidates
                    if row[o] is None:
                        row[o] = OutputFit(Expression.constant(0.0, self.cut(self.search_rows[m][0], o).shape[1]),
                                           [], math.nan)
        return specs

    def place(self, results: Sequence[OutputFit]) -> None:
        self.results = list(results)
        for (m, o), fit in zip(self.targets, results):
            if m >= 0:
                self.fits[m][o] = fit
            else:
                self.searched[o].append(fit)

    # ------------------------------------------------------------------ step 3: pooling and refits
    def pool(self) -> None:
        """Each member's choice among every member's (or the shared searches') candidates, then
        every law whose constants the member's own rows have not all fitted yet refitted on them:
        every law searched without the shell, and every law taken from another member or search."""
        s = self.settings
        fixed = [k and not s.refit_known for k in self.known]  # used as the user wrote them
        refit = {(m, o) for m in range(self.members) for o in range(self.outputs)
                 if self.shell is not None and not fixed[o]}
        if s.pool or self.shared is not None:
            taken = 0
            for o in range(self.outputs):
                if self.known[o]:
                    continue
                own = [self.column(r, o) for r in self.rows]
                if self.shell is None:
                    choose_on, within = [self.column(r, o) for r in self.inside], [None] * self.members
                else:  # one object for all members, which pooling scores once
                    choose_on, within = [self.column(self.shell, o)] * self.members, [self.column(r, o) for r in self.inside]
                members = pool_output([row[o] for row in self.fits], own, choose_on, within, s, self.searched[o])
                refit.update((m, o) for m in members)
                taken += len(members)
                for m in members if self.searched[o] else ():  # the shared searches' time, spread over their members
                    self.fits[m][o].seconds = sum(f.seconds for f in self.searched[o]) / len(members)
            log.info("%s: %d of %d member fits chose %s", "shared searches" if self.shared else "pooled candidates",
                     taken, self.members * self.outputs,
                     f"among {self.shared} shared searches per output on {len(self.shared_rows[1])} rows"
                     if self.shared else "another member's candidate")
        self._measure_composed_reward()
        for m, o in sorted(refit):
            fit, (x, y) = self.fits[m][o], self.rows[m]
            refitted = refit_law(fit.expression, self.cut(x, o), y[:, o])
            fit.front, fit.expression = with_refit(fit.front, fit.expression, refitted), refitted

    def _measure_composed_reward(self) -> None:
        """The reward's held-out errors as the planner gets it: of each member's own next observation."""
        if self.reward is None:
            return
        r, w = self.reward, self.width
        for m, row in enumerate(self.fits):
            composed = compose_reward(row[r].expression, [f.expression for f in row[:r]], self.settings.delta)
            row[r].inside = mse(composed, (self.inside[m][0][:, :w], self.inside[m][1][:, r]))
            if self.shell is not None:
                row[r].beyond = mse(composed, (self.shell[0][:, :w], self.shell[1][:, r]))

    # ------------------------------------------------------------------ step 4: the reward over the next state
    def compose(self) -> List[Expression]:
        """Each member's reward law over the next observation put in terms of its own dynamics
        laws; returns those laws (empty where the reward is not over the next observation)."""
        if self.reward is None:
            return []
        laws = []
        for row in self.fits:
            fit, dynamics = row[self.reward], [f.expression for f in row[:self.reward]]
            laws.append(fit.expression)
            fit.expression = compose_reward(fit.expression, dynamics, self.settings.delta)
            fit.front = [replace(e, expression=compose_reward(e.expression, dynamics, self.settings.delta))
                         for e in fit.front]
        return laws

    # ------------------------------------------------------------------ step 5: noise models
    def noise_specs(self, correction: Optional[Correction]) -> Specs:
        """On the final expressions' residuals, less the ``correction`` where there is one, so every
        member's noise is what its own model leaves (after pooling, refits and the correction), on
        rows that fitted none of its constants (the correction's: it learns on the member's rows)."""
        def left(m: int, rows: Rows) -> Rows:
            x = rows[0][:, :self.width]
            return x, rows[1] if correction is None else rows[1] - correction.values(m, x)

        inside = [left(m, rows) for m, rows in enumerate(self.inside)]
        own = [left(m, rows) for m, rows in enumerate(self.finite)]

        def spec(m: int, o: int):
            return lambda t: (self.fits[m][o].expression, (inside[m][0], inside[m][1][:, o]),
                              (own[m][0], own[m][1][:, o]), self.settings,
                              fit_seed(self.seed, m, o, self.round_index), t)

        return [(f"member {m} {self.names[o]} noise", spec(m, o))
                for m in range(self.members) for o in range(self.outputs)]


def fit_round(data: Sequence[Rows], settings: FitSettings, *, seed: int, round_index: int,
              time_limit: Optional[float] = None, previous: Optional[Previous] = None,
              backend: Optional[Backend] = None, names: Optional[Sequence[str]] = None,
              progress: Optional[bool] = None, correct: Optional[Correct] = None) -> RoundResult:
    """Fits every output of every member: one search per member on its own rows, or (where
    ``budget.max_searches`` binds) a few per output on all members' rows that every member chooses
    among and refits on its own.

    Args:
        data: per member, inputs (N_m, D) and targets (N_m, out); rows may hold NaN or inf.
        settings: how each output is fitted (:class:`~mbrl_symbolic.fitting.FitSettings`).
        seed, round_index: fit (member, output) of round ``round_index`` is seeded from
            ``(seed, member, output, round_index)`` (shared search ``k`` as member
            ``members + 1 + k``), so the result does not depend on the backend.
        time_limit: a wall-clock safety net for the whole round, or None: a sequential backend
            gives each fit what is left of the round shared among the fits left, a parallel one a
            fixed share (whole seconds, at least 1; never above the regressor's own ``max_time``).
            Fits it stops depend on the machine's speed: the round warns (``RuntimeWarning``).
        previous: the previous round's ``(expressions, held-out errors)``, each ``[member][output]``,
            for ``reuse.tolerance``; where the reward is searched over the next observation, the
            reward's is its law over the inputs and the next observation (``reward_laws``).
        backend: where the fits run (:mod:`mbrl_symbolic.backends`); serial by default.
        names: output names for the log and the progress bar.
        progress: a progress bar on the console; None shows it on an interactive terminal only.
        correct: fits what the final laws leave (a model's learned residuals): called with the
            final ``[member][output]`` expressions, it returns what is added to them, or None. The
            noise models are fitted on what both leave; the result carries it as ``correction``.

    Raises:
        ValueError: when a member has no finite row.
        FitError: when a fit fails; nothing of the round is kept.
    """
    start = time.perf_counter()
    backend = backend or SerialBackend()
    outputs = data[0][1].shape[1]
    r = _Round(data, settings, seed, round_index, previous, names or [f"output {o}" for o in range(outputs)])
    deadline = None if time_limit is None else start + time_limit
    r.hold_out()
    r.place(run_jobs(r.plan(), fit_output, backend, time_limit, deadline, f"symbolic fit {round_index + 1}",
                     progress))
    r.pool()
    reward_laws = r.compose()
    correcting = time.perf_counter()
    correction = None if correct is None else correct([[f.expression for f in row] for row in r.fits])
    correcting = time.perf_counter() - correcting  # logged by the correction itself, not as the searches'
    if settings.noise_model is not None:
        left = None if deadline is None else deadline - time.perf_counter()
        logvars = run_jobs(r.noise_specs(correction), fit_noise_model, backend, left, deadline,
                           f"noise models {round_index + 1}", progress)
        for i, logvar in enumerate(logvars):
            r.fits[i // outputs][i % outputs].logvar = logvar
    time_bound = sum(f.time_bound for f in r.results)
    warn_time_bound(time_bound, len(r.results), time_limit, round_index)
    result = log_round(r.fits, r.rows, r.finite, r.cut, r.names, settings, r.out_of_bag, r.inside, r.shell,
                       reward_laws, r.dropped, time_bound, time.perf_counter() - start - correcting, round_index)
    result.correction = correction
    return result
