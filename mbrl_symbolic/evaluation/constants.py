"""The flat constant vector of an ensemble's ``[member][output]`` expressions: member by member,
output by output, each expression's constants in prefix order. Evaluators address it by offset;
the ensemble owns it (an ``nn.Parameter``) and writes it back into expressions."""
from typing import List, Sequence

from mbrl_symbolic.expression import Expression


def constant_offsets(members: Sequence[Sequence[Expression]]) -> List[List[int]]:
    """``offsets[m][o]``: where ``members[m][o]``'s constants start in the flat vector."""
    offsets, start = [], 0
    for row in members:
        offsets.append([])
        for expr in row:
            offsets[-1].append(start)
            start += len(expr.constants)
    return offsets


def flat_constants(members: Sequence[Sequence[Expression]]) -> List[float]:
    """The flat vector of ``members[m][o]``'s current constants."""
    return [c for row in members for expr in row for c in expr.constants]


def members_with_constants(members: Sequence[Sequence[Expression]], values: Sequence[float]
                           ) -> List[List[Expression]]:
    """``members[m][o]`` with their constants taken from the flat vector ``values`` (as long as
    :func:`flat_constants` of ``members``)."""
    values, expected = list(values), len(flat_constants(members))
    if len(values) != expected:
        raise ValueError(f"{len(values)} values for {expected} constants")
    offsets = constant_offsets(members)
    return [[expr.with_constants(values[start:start + len(expr.constants)]) for expr, start in zip(row, starts)]
            for row, starts in zip(members, offsets)]
