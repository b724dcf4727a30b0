"""Which rule should choose each member's expression from its search's Pareto front?

For each training size, seed and noise level: collect random-policy CartPole transitions (with
Gaussian noise of `measure.noise` x each target's standard deviation added to the next states, if
any), run one PETS training round of the symbolic model (its Operon fronts are kept in the model),
then apply every selection rule to the same fronts: `one_se` (the smallest candidate within one
standard error of the lowest out-of-bag error), `best` (lowest out-of-bag error), `bic` and `mdl`
(Operon's criteria on the training rows). Each chosen expression is scored on clean held-out
transitions (the same ones for every job). Rows: one per rule, member and output; the summary
(`model_selection_summary.md`) gives the median size and held-out NMSE per rule, size, noise and
output.

    .venv/bin/python scripts/model_selection.py -m measure.size=20,200,1000 seed=0,1,2 \
        measure.noise=0,0.01 [hydra/launcher=local]

Settings: scripts/conf/model_selection.yaml (`measure.*`, and any mbrl-symbolic key); rows and the
summary go to `measure.out` (exp/model_selection), and a rerun skips the points already measured
(scripts/_sweep.py).
"""
import pathlib
from typing import Dict, List

import numpy as np
import omegaconf
import torch

import _common
import _sweep
from mbrl_symbolic.algebra import size
from mbrl_symbolic.evaluation import compile_expression
from mbrl_symbolic.front import SELECTION_RULES, select_from_front

OUTPUTS = ["x", "x_dot", "theta", "theta_dot"]
TEST_SEED = 1000  # the held-out transitions: one set for every job
# paired_se compares candidates row by row on the rows they were chosen on, which a model's fronts do
# not keep; the other scripts measure it with dynamics_model.selection.rule=paired_se.
RULES = tuple(rule for rule in SELECTION_RULES if rule != "paired_se")


def measure(cfg: omegaconf.DictConfig) -> List[Dict]:
    m, seed = cfg.measure, cfg.seed
    n, noise = int(m.size), float(m.noise)
    env, _, _, buffer = _common.random_data(cfg, n, seed)
    test = _common.random_data(cfg, m.n_test, TEST_SEED)[3].get_all()
    if noise:
        rng = np.random.default_rng(10_000 + seed)
        delta = buffer.next_obs[:n] - buffer.obs[:n]
        buffer.next_obs[:n] += noise * delta.std(axis=0) * rng.standard_normal(delta.shape)
    model = _common.build_model(cfg, env)
    _common.train_round(cfg, model, _common.build_trainer(cfg, model), buffer)
    x = torch.tensor(np.concatenate([test.obs, test.act], axis=1), dtype=torch.float64)
    target = test.next_obs - test.obs
    rows = []
    for member, outputs in enumerate(model.model.fronts):
        for o, front in enumerate(outputs):
            for rule in RULES:
                expr = front[select_from_front(front, rule)].expression
                with torch.no_grad():
                    pred = compile_expression(expr, 0)(x, torch.tensor(expr.constants, dtype=torch.float64)).numpy()
                nmse = float(np.mean((pred - target[:, o]) ** 2) / target[:, o].var())
                rows.append({"size_n": n, "seed": seed, "noise": noise, "rule": rule, "member": member,
                             "output": OUTPUTS[o], "nodes": int(size(expr)), "heldout_nmse": nmse})
    return rows


def summarise(rows: List[Dict], out: pathlib.Path) -> None:
    """``model_selection_summary.md``: median over seeds and members of the nodes and held-out NMSE
    of the velocities' chosen expressions, per size, noise, output and rule."""
    rows = [r for r in rows if r["output"] in ("x_dot", "theta_dot")]
    table = []
    for n in sorted({r["size_n"] for r in rows}):
        for noise in sorted({r["noise"] for r in rows}):
            for output in ("x_dot", "theta_dot"):
                sel = _sweep.cells(rows, size_n=n, noise=noise, output=output)
                cells = []
                for rule in RULES:
                    mine = _sweep.cells(sel, rule=rule)
                    cells.append(f"{np.median([r['nodes'] for r in mine]):.0f} nodes, "
                                 f"{np.median([r['heldout_nmse'] for r in mine]):.1e}")
                table.append([n, noise, output, *cells])
    text = _common.markdown_table(["transitions", "noise", "output", *RULES], table)
    (out / "model_selection_summary.md").write_text(text)
    print("median over seeds and members: sympy nodes, held-out NMSE\n" + text)


if __name__ == "__main__":
    _sweep.main("model_selection", measure)
