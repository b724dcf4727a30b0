"""The rows a round fits on and holds out: each member's bootstrap rows in canonical order, its
out-of-bag rows, the held-out shell of the data, and the next observation a reward law reads."""
from typing import List, Optional, Sequence, Tuple

import numpy as np

from mbrl_symbolic.expression import Expression

Rows = Tuple[np.ndarray, np.ndarray]


def canonical_rows(x: np.ndarray, y: np.ndarray) -> Rows:
    """A member's bootstrap multiset in sorted order, with repetitions of whole epochs divided out,
    so that the rows a round fits on do not depend on batch size or epoch count."""
    rows, counts = np.unique(np.concatenate([x, y], axis=1), axis=0, return_counts=True)
    counts = counts // np.gcd.reduce(counts)
    rows = np.repeat(rows, counts, axis=0)
    return rows[:, : x.shape[1]], rows[:, x.shape[1]:]


def _joined(data: Sequence[Rows]) -> List[np.ndarray]:
    return [np.ascontiguousarray(np.concatenate([x, y], axis=1)) for x, y in data]


def _as_rows(rows: np.ndarray) -> np.ndarray:
    """Each row of ``rows`` (N, K) as one opaque item (N,), equal where the rows' bytes are."""
    rows = np.ascontiguousarray(rows)
    return rows.view(np.dtype((np.void, rows.dtype.itemsize * rows.shape[1]))).ravel()


def _without(rows: np.ndarray, excluded: np.ndarray, width: int) -> Rows:
    """The rows of ``rows`` (inputs, then targets, as one array) that ``excluded`` lacks, as (x, y)."""
    kept = rows[~np.isin(_as_rows(rows), _as_rows(excluded))]
    return kept[:, :width], kept[:, width:]


def out_of_bag(data: Sequence[Rows]) -> List[Rows]:
    """Per member, the rows of the other members' samples that its own sample lacks."""
    rows = _joined(data)
    union = np.unique(np.concatenate(rows), axis=0)
    return [_without(union, own, data[0][0].shape[1]) for own in rows]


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
    rows = _joined(data)
    union = np.unique(np.concatenate(rows), axis=0)
    n_shell = int(fraction * len(union))
    if n_shell < 3 or len(union) - n_shell < 3:
        return None
    z = union[:, :width][:, :inputs]
    std = z.std(axis=0)
    distance = np.linalg.norm((z - z.mean(axis=0)) / np.where(std > 1e-12, std, 1.0), axis=1)
    shell = union[np.argsort(-distance, kind="stable")[:n_shell]]
    return [_without(own, shell, width) for own in rows], (shell[:, :width], shell[:, width:])


def without_shell(rows: Sequence[Rows], shell: Rows) -> List[Rows]:
    """Each of ``rows`` without the rows of ``shell``."""
    excluded = np.concatenate(shell, axis=1)
    return [_without(np.concatenate([x, y], axis=1), excluded, x.shape[1]) for x, y in rows]


def union_rows(data: Sequence[Rows]) -> Rows:
    """Every distinct row of the members' samples, once."""
    union = np.unique(np.concatenate(_joined(data)), axis=0)
    width = data[0][0].shape[1]
    return union[:, :width], union[:, width:]


def finite_rows(data: Sequence[Rows]) -> Tuple[List[Rows], int]:
    """Each member's rows without those holding NaN or inf, and how many were dropped in all.

    Raises:
        ValueError: when a member has no finite row.
    """
    finite_data, dropped = [], 0
    for m, (x, y) in enumerate(data):
        finite = np.isfinite(x).all(axis=1) & np.isfinite(y).all(axis=1)
        dropped += int((~finite).sum())
        if not finite.any():
            raise ValueError(f"member {m} has no finite training transition: every row holds NaN or inf; "
                             "check the environment's observations and rewards.")
        finite_data.append((x[finite], y[finite]))
    return finite_data, dropped


def next_state_rows(x: np.ndarray, y: np.ndarray, delta: Sequence[bool]) -> np.ndarray:
    """Inputs ``x`` (N, D) whose first columns are the observation, with the next observation
    after them, from the observation targets ``y[:, :obs]`` (changes where ``delta``): (N, D + obs)."""
    n = len(delta)
    return np.concatenate([x, np.where(np.asarray(delta), x[:, :n] + y[:, :n], y[:, :n])], axis=1)


def subsample(x: np.ndarray, t: np.ndarray, limit: Optional[int], rng: np.random.Generator) -> Rows:
    """At most ``limit`` of the rows, drawn without replacement and kept in order (None: all)."""
    if limit is None or len(t) <= limit:
        return x, t
    index = np.sort(rng.choice(len(t), size=limit, replace=False))
    return x[index], t[index]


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
