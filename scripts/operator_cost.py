"""What each operator added to the search costs: one search per output of a textbook system
(scripts/_systems.py) with the smooth set (`regressor.allowed_symbols`) plus `measure.extra`, on
the same rows and seed, as the model's searches run (``fit_output`` with the model's settings).

For each system, seed and added operator set (`none`, `div`, `exp`, `log`, `div,exp,log`): the
trajectory of new_initial_conditions.py (`measure.steps` steps under MBRL-lib's RandomAgent from
the training start), its rows split at random into 80 % searched and 20 % held out; per output,
the search's seconds and its chosen law's held-out NMSE and size. The summary
(`operator_cost_summary.md`) gives, per added set, the mean seconds per search and the median
held-out NMSE over outputs and seeds, each as a ratio to the smooth set's on the same rows.

    .venv/bin/python scripts/operator_cost.py -m measure.system=pendulum,van_der_pol,duffing,spring \
        "measure.extra=none,div,exp,log,'div,exp,log'" seed=0

Settings: scripts/conf/operator_cost.yaml; rows and the summary go to `measure.out`.
"""
import pathlib
from typing import Dict, List

import numpy as np

import _common
import _sweep
from mbrl_symbolic.algebra import size
from mbrl_symbolic.fitting import fit_output, mse
from mbrl_symbolic.regressors.base import symbol_list


def measure(cfg) -> List[dict]:
    m, seed = cfg.measure, cfg.seed
    env, _, _, buffer = _common.random_data(cfg, m.steps, seed)
    settings = _common.build_model(cfg, env).model.settings
    data = buffer.get_all()
    x, y = np.concatenate([data.obs, data.act], axis=1), data.next_obs - data.obs
    order = np.random.default_rng(seed).permutation(len(x))
    searched, held = order[: int(0.8 * len(x))], order[int(0.8 * len(x)):]
    base = symbol_list(settings.regressor.allowed_symbols)
    extra = [] if m.extra == "none" else [s for s in symbol_list(m.extra) if s not in base]
    symbols = ",".join(base + extra)
    rows = []
    for o in range(y.shape[1]):
        fit = fit_output(x[searched], y[searched, o], settings, seed * 100 + o, None, (x[held], y[held, o]),
                         symbols=symbols)
        rows.append({"system": m.system, "seed": seed, "extra": m.extra, "output": o, "seconds": round(fit.seconds, 2),
                     "heldout_nmse": mse(fit.expression, (x[held], y[held, o])) / max(float(np.var(y[held, o])), 1e-300),
                     "nodes": size(fit.expression)})
    return rows


def summarise(rows: List[Dict], out: pathlib.Path) -> None:
    """``operator_cost_summary.md``: per added set, mean seconds per search and median held-out
    NMSE and nodes, and their ratios to the smooth set's (``none``) on the same rows."""
    key = lambda r: (r["system"], r["seed"], r["output"])  # noqa: E731
    smooth = {key(r): r for r in rows if r["extra"] == "none"}
    table = []
    for extra in sorted({r["extra"] for r in rows}, key=lambda e: (e != "none", len(e), e)):
        sel = [r for r in rows if r["extra"] == extra and key(r) in smooth]
        if not sel:
            continue
        seconds = np.mean([r["seconds"] for r in sel]) / np.mean([smooth[key(r)]["seconds"] for r in sel])
        nmse = [r["heldout_nmse"] / max(smooth[key(r)]["heldout_nmse"], 1e-300) for r in sel]
        table.append([extra, len(sel), f"{np.mean([r['seconds'] for r in sel]):.1f}", f"{seconds:.2f}",
                      f"{np.median([r['heldout_nmse'] for r in sel]):.1e}", f"{np.median(nmse):.2f}",
                      f"{np.median([r['nodes'] for r in sel]):.0f}"])
    header = ["added to the smooth set", "searches", "seconds per search", "x the smooth set's",
              "held-out NMSE (median)", "x the smooth set's (median)", "nodes (median)"]
    text = _common.markdown_table(header, table)
    (out / "operator_cost_summary.md").write_text(text)
    print(text)


if __name__ == "__main__":
    _sweep.main("operator_cost", measure)
