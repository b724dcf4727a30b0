"""A fitted ensemble as a researcher reads it: every member's equations as text and LaTeX, its
candidates and noise models (``equations.json``), and the elites' equations as Markdown
(``equations.md``)."""
import logging
import math
from typing import Any, Dict, Optional, Sequence

import sympy

from mbrl_symbolic.algebra import to_sympy
from mbrl_symbolic.expression import Expression
from mbrl_symbolic.front import FrontEntry
from mbrl_symbolic.variables import Variables

log = logging.getLogger(__name__)


def noise_term(logvar: Expression, variables: Variables, digits: int = 4) -> str:
    """A noise model as the reader writes it: ``N(0, 0.01^2)`` for a constant log-variance,
    ``N(0, exp(...))`` for one that depends on the inputs."""
    if len(logvar.nodes) == 1 and logvar.nodes[0][0] == "const":
        return f"N(0, {math.exp(0.5 * float(logvar.nodes[0][1])):.{digits}g}^2)"
    symbols = [sympy.Symbol(name, real=True) for name in variables.inputs]
    form = to_sympy(logvar, symbols)
    form = form.xreplace({f: sympy.Float(f, digits) for f in form.atoms(sympy.Float)}) if digits else form
    return f"N(0, exp({form}))"


def report(members: Sequence[Sequence[Expression]], elites: Sequence[int], variables: Variables,
           fit_rounds: int, digits: int = 4, fronts: Sequence[Sequence[Sequence[FrontEntry]]] = (),
           logvars: Sequence[Sequence[Expression]] = (),
           held_out: Sequence[Sequence[Sequence[float]]] = (),
           reward_laws: Sequence[Expression] = (), time_bound_fits: int = 0,
           explained: Optional[Dict[str, Any]] = None) -> Dict[str, Any]:
    """Every member's equations as text and LaTeX, with the elites marked, each output's
    candidates (``fronts[m][o]``) as size, held-out mean squared error and equation, and the noise
    models of a probabilistic ensemble (``equations.json``).

    Args:
        members: ``members[m][o]``, the ensemble's expressions.
        elites: the elite members' indices.
        variables: the names the equations are written in.
        fit_rounds: training rounds so far.
        digits: significant digits of the constants shown (0: all).
        fronts: ``fronts[m][o]``, the candidates (empty: none shown).
        logvars: ``logvars[m][o]``, the noise models' log-variances (empty: a deterministic model).
        held_out: ``(inside, beyond)``, each ``[m][o]``: the laws' held-out mean squared errors on
            unseen rows among the fitted ones and on the rows beyond them (NaN: not held out), as
            ``held_out: {output: {inside, beyond}}`` (JSON null for NaN); empty: not shown.
        reward_laws: per member, its reward law over the inputs and the next observation, which
            ``members[m][-1]`` composes with the member's dynamics laws, as ``reward_law: {equation,
            latex}``; empty: none.
        time_bound_fits: searches that the wall-time safety net stopped (their laws depend on the
            machine's speed), as ``time_bound_fits``.
        explained: with residual members, ``keep``, ``law_r2`` and ``with_residual_r2``, each
            ``[m][o]`` (:class:`mbrl_symbolic.residuals.Residuals`), as ``explained: {output: {law,
            residual_adds, residual}}``: the shares of held-out variance; None: not shown.
    """
    entries = []
    for m, outputs in enumerate(members):
        eqs = variables.equations(outputs, digits)
        entries.append({
            "member": m,
            "elite": m in elites,
            "equations": {str(e.lhs): str(e.rhs) for e in eqs},
            "latex": {sympy.latex(e.lhs): sympy.latex(e.rhs) for e in eqs},
        })
        if reward_laws:
            law = variables.reward_law(reward_laws[m], digits)
            entries[-1]["reward_law"] = {"equation": str(law.rhs), "latex": sympy.latex(law.rhs)}
        if logvars:
            entries[-1]["noise"] = {str(eq.lhs): noise_term(lv, variables, digits) for eq, lv in zip(eqs, logvars[m])}
        if held_out:
            entries[-1]["held_out"] = {
                str(eq.lhs): {"inside": _finite(held_out[0][m][o]), "beyond": _finite(held_out[1][m][o])}
                for o, eq in enumerate(eqs)}
        if explained is not None:
            entries[-1]["explained"] = {
                str(eq.lhs): {"law": _finite(explained["law_r2"][m][o]), "residual": bool(explained["keep"][m][o]),
                              "residual_adds": _finite(explained["with_residual_r2"][m][o] - explained["law_r2"][m][o])
                              if explained["keep"][m][o] else 0.0}
                for o, eq in enumerate(eqs)}
        if fronts:
            entries[-1]["fronts"] = {
                str(eq.lhs): [{"size": c.size, "error": _finite(c.error),
                               "equation": str(variables.equation(o, c.expression, digits).rhs)} for c in front]
                for o, (eq, front) in enumerate(zip(eqs, fronts[m]))}
    return {"fit_rounds": fit_rounds, "elite_models": list(elites), "inputs": list(variables.inputs),
            "time_bound_fits": int(time_bound_fits), "members": entries}


def _shown(value: Optional[float]) -> str:
    return "not measured" if value is None else f"{value:.2g}"


def _finite(value: float) -> Optional[float]:
    return float(value) if math.isfinite(value) else None


def _explained(lhs: str, e: Dict[str, Any]) -> str:
    law = "not measured" if e["law"] is None else f"{100 * e['law']:.1f} %"
    added = f"its residual adds {100 * (e['residual_adds'] or 0):.1f} %" if e["residual"] else "no residual (a pure law)"
    return f"- share of the held-out variance of {lhs} that the law explains: {law}; {added}"


def markdown(report: Dict[str, Any]) -> str:
    """The elites' equations of a :func:`report` as Markdown with LaTeX (``equations.md``)."""
    lines = [f"# Learned equations after fit {report['fit_rounds']}", ""]
    if report.get("time_bound_fits"):
        lines += [f"**Warning:** {report['time_bound_fits']} searches stopped at the wall-time safety net "
                  "(dynamics_model.budget.fit_time_limit): these laws depend on this machine's speed, not on the seed "
                  "and the data alone.", ""]
    for entry in report["members"]:
        if entry["elite"]:
            lines += [f"## Member {entry['member']} (elite)", ""]
            law = entry.get("reward_law")
            lines += [f"$$ {lhs} = {rhs} $$" for lhs, rhs in entry["latex"].items() if not (law and lhs == "reward")]
            if law:  # the composed form repeats the dynamics laws; the law reads over their result
                lines += [f"$$ reward = {law['latex']} $$", "- the reward of the next observation (the primed "
                          "names) that this member's equations above predict"]
            lines += [f"- noise of {lhs}: `{term}`" for lhs, term in entry.get("noise", {}).items()]
            lines += [f"- held-out mean squared error of {lhs}: {_shown(e['inside'])} on unseen rows inside the data, "
                      f"{_shown(e['beyond'])} beyond it" for lhs, e in entry.get("held_out", {}).items()]
            lines += [_explained(lhs, e) for lhs, e in entry.get("explained", {}).items()]
            lines.append("")
    return "\n".join(lines)


def log_elites(report: Dict[str, Any]) -> None:
    """Logs each elite's equations of a :func:`report` (its reward as its law over the next
    observation, where it has one)."""
    for entry in report["members"]:
        if entry["elite"]:
            shown = dict(entry["equations"], **({"reward": entry["reward_law"]["equation"]}
                                                 if "reward_law" in entry else {}))
            log.info("member %d equations: %s", entry["member"], "; ".join(f"{lhs} = {rhs}" for lhs, rhs in shown.items()))
