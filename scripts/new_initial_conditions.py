"""Laws beyond the data: fit on one trajectory, roll out open-loop from its start and from a new one.

For each textbook system of scripts/_systems.py (42 of them: physics, chemistry, biology and
ecology, chaos), seed and model setting: collect one trajectory of `measure.steps` steps under
MBRL-lib's RandomAgent (a weak random forcing) from the system's training start, train the model
with one PETS training round on it (MBRL-lib's ModelTrainer), then roll each elite out open-loop,
under recorded actions, (a) from the training start along the training trajectory and (b) from a
new start farther out, along a new trajectory of the true system. Rollouts run over the system's
horizon (`_systems.horizon`: the trajectory's length, or 3 Lyapunov times for a chaotic system).
The score is the rollout's R^2 against the true states (mean over state dimensions), median over
elites; a rollout "holds" when it is at least `measure.holds`. The summary is
`new_initial_conditions_summary.md`: per system, then per field and per kind of law.

    .venv/bin/python scripts/new_initial_conditions.py -m measure.system=$(.venv/bin/python scripts/_systems.py) \
        seed=0,1,2

(`scripts/_systems.py six` names the six systems of release 1.0 instead; any comma-separated
list of names works too.)

Settings: scripts/conf/new_initial_conditions.yaml (`measure.*`, and any mbrl-symbolic key); rows and
the summary go to `measure.out` (exp/new_initial_conditions), and a rerun skips the points already
measured (scripts/_sweep.py).
"""
import pathlib
from typing import Dict, List

import numpy as np

import _common
import _sweep
import _systems
from mbrl_symbolic.settings import Holdout


def open_loop_r2(ens, start: np.ndarray, actions: np.ndarray, states: np.ndarray) -> float:
    """The median over elites of the R^2 of an open-loop rollout from ``start`` under ``actions``
    (T, act) against the true ``states`` (T, obs) after each step, mean over state dimensions."""
    scores = []
    for m in ens.elite_models:
        s, predicted = start.astype(np.float64), []
        for a in actions:
            out = ens.predict(np.concatenate([s, a])[None])[m, 0, : len(s)]
            s = s + out  # the wrapper's targets are state deltas
            predicted.append(s)
        residual = ((np.array(predicted) - states) ** 2).sum(axis=0)
        total = ((states - states.mean(axis=0)) ** 2).sum(axis=0)
        scores.append(float(np.mean(1 - residual / np.maximum(total, 1e-12))))
    return float(np.median(scores))


def measure(cfg) -> dict:
    m, seed = cfg.measure, cfg.seed
    env, _, _, buffer = _common.random_data(cfg, m.steps, seed)
    model = _common.build_model(cfg, env)
    train_s = _common.train_round(cfg, model, _common.build_trainer(cfg, model), buffer)
    data, horizon = buffer.get_all(), _systems.horizon(m.system, m.steps)
    same = open_loop_r2(model.model, data.obs[0], data.act[:horizon], data.next_obs[:horizon])
    # A new trajectory of the true system from the new start, under new random actions.
    rng = np.random.default_rng(seed + 1000)
    obs, _ = env.reset(options={"start": env.unwrapped.new_start})
    start, actions, states = obs, rng.uniform(-1, 1, (horizon, 1)).astype(np.float32), []
    for a in actions:
        obs, *_ = env.step(a)
        states.append(obs)
    new = open_loop_r2(model.model, start, actions, np.array(states))
    # The fit's own settings, as the model holds them: pooling is no longer a user's key.
    settings = model.model.settings
    name = Holdout(settings.selection.holdout).value + (" + pool" if settings.pool else "")
    if settings.operator_sets():  # the operators every other search adds
        name += " + " + (settings.selection.alternative_symbols or "")
    system = _systems.SYSTEMS[m.system]
    # The operators of the elites' laws, to count the laws written with a division, exp or log.
    ens = model.model
    operators = sorted({node[0] for e in ens.elite_models for law in ens.expressions()[e] for node in law.nodes}
                       - {"var", "const"})
    return {"system": m.system, "field": system.field, "law": system.law, "seed": seed, "selection": name,
            "r2_same_start": same, "r2_new_start": new, "holds_same_start": same >= m.holds,
            "holds_new_start": new >= m.holds, "train_s": round(train_s, 1), "law_operators": operators}


def summarise(rows: List[Dict], out: pathlib.Path) -> None:
    """``new_initial_conditions_summary.md``: per system and selection (``selection.holdout``, with
    `` + pool`` where the fit pools the members' candidates, ``FitSettings.pool``, and the
    ``selection.alternative_symbols`` every other search adds), R^2 median
    [min, max] over seeds from each start, how many rollouts hold (R^2 >= ``measure.holds``) and
    the round's seconds, and for a rational, exponential or logarithmic law the seeds whose elites'
    laws use its operator (``div``, ``exp``, ``log``); then the rollouts that hold per field, per
    kind of law and in all."""
    table = []
    for system in sorted({r["system"] for r in rows}):
        for holdout in sorted({r["selection"] for r in rows}):
            sel = _sweep.cells(rows, system=system, selection=holdout)
            if not sel:
                continue
            held = [sum(r[k] for r in sel) for k in ("holds_same_start", "holds_new_start")]
            own = {"rational": "div", "exponential": "exp", "logarithmic": "log"}.get(sel[0].get("law", ""))
            written = f"{sum(own in r.get('law_operators', []) for r in sel)}/{len(sel)}" if own else ""
            table.append([system, sel[0].get("field", ""), sel[0].get("law", ""), holdout,
                          _common.median_range([r["r2_same_start"] for r in sel], "{:.3f}"),
                          _common.median_range([r["r2_new_start"] for r in sel], "{:.3f}"),
                          f"{held[0]}/{len(sel)}", f"{held[1]}/{len(sel)}",
                          _common.median_range([r["train_s"] for r in sel], "{:.0f}"), written])
    for key in ("field", "law", None):
        for value in sorted({r.get(key, "") for r in rows}) if key else ["all"]:
            for holdout in sorted({r["selection"] for r in rows}):
                sel = _sweep.cells(rows, selection=holdout, **({key: value} if key else {}))
                if sel:
                    held = [sum(r[k] for r in sel) for k in ("holds_same_start", "holds_new_start")]
                    table.append([f"**{value}**", "", "", holdout, "", "", f"{held[0]}/{len(sel)}",
                                  f"{held[1]}/{len(sel)}", f"mean {np.mean([r['train_s'] for r in sel]):.1f}", ""])
    header = ["system", "field", "law", "selection", "R^2 from the training start", "R^2 from a new start",
              "hold (training start)", "hold (new start)", "round (s)", "laws with its operator"]
    text = _common.markdown_table(header, table)
    (out / "new_initial_conditions_summary.md").write_text(text)
    print(text)


if __name__ == "__main__":
    _sweep.main("new_initial_conditions", measure)
