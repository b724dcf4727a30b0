"""Open-loop prediction error: constants fitted on one-step errors against constants fine-tuned on
k-step rollouts (`dynamics_model.multistep.horizon`).

For each environment, seed and horizon setting: one PETS training round of the symbolic model on
`measure.n` random-policy transitions, then open-loop rollouts of `measure.steps` steps from every
window of held-out random-policy trajectories that long, under the recorded actions. The score is
each elite's squared error per observation dimension over the steps, divided by the dimension's
variance, averaged (an NMSE over the rollout). Both horizon settings of a seed train on the same
data and are scored on the same held-out windows (both are drawn from the seed). The summary is
`open_loop_summary.md`.

    .venv/bin/python scripts/open_loop.py -m overrides=pets_cartpole,pets_inv_pendulum seed=0,1,2 \
        dynamics_model.multistep.horizon=1,15 [hydra/launcher=local]

Settings: scripts/conf/open_loop.yaml (`measure.*`, and any mbrl-symbolic key); rows and the summary
go to `measure.out` (exp/open_loop), and a rerun skips the points already measured (scripts/_sweep.py).
"""
import pathlib
from typing import Dict, List

import numpy as np
import omegaconf
import torch

import _common
import _sweep
from mbrl_symbolic.evaluation import compile_expression, constant_offsets, flat_constants
from mbrl_symbolic.fitting.multistep import rollout, windows


def score(model, test, steps: int) -> tuple:
    ens = model.model
    delta = list(ens.settings.delta)
    data = test.get_all()
    x = np.concatenate([data.obs, data.act], axis=1).astype(np.float64)
    y = np.concatenate([data.next_obs - data.obs, data.rewards[:, None]], axis=1)[:, :ens.out_size].astype(np.float64)
    start, actions, targets = (torch.as_tensor(a, dtype=torch.float64) for a in windows(x, y, delta, steps, 1000))
    if not len(start):
        return 0, float("nan")
    scale = targets.reshape(-1, targets.shape[-1]).var(dim=0).clamp_min(1e-12)
    errors = []
    for m in ens.elite_models:
        outputs = [ens.expressions()[m][: len(delta)]]
        programs = [compile_expression(e, k) for e, k in zip(outputs[0], constant_offsets(outputs)[0])]
        c = torch.tensor(flat_constants(outputs), dtype=torch.float64)

        def guard(out: torch.Tensor) -> torch.Tensor:  # each step's outputs, as the planner sees them
            return ens.guard(torch.nn.functional.pad(out, (0, ens.out_size - len(delta))))[:, : len(delta)]

        with torch.no_grad():
            predicted = rollout(programs, c, start, actions, delta, guard)
        errors.append(float((((predicted - targets) ** 2) / scale).mean()))
    return len(start), float(np.mean(errors))


def measure(cfg: omegaconf.DictConfig) -> dict:
    m, seed = cfg.measure, cfg.seed
    env, _, _, buffer = _common.random_data(cfg, m.n, seed)
    test = _common.random_data(cfg, m.n_test, seed + 1000)[3]
    model = _common.build_model(cfg, env)
    train_s = _common.train_round(cfg, model, _common.build_trainer(cfg, model), buffer)
    n_windows, nmse = score(model, test, m.steps)
    return {"env": _sweep.choice("overrides"), "system": str(cfg.overrides.env), "seed": seed,
            "multistep_horizon": int(cfg.dynamics_model.multistep.horizon), "steps": int(m.steps),
            "windows": n_windows, "open_loop_nmse": nmse, "train_s": round(train_s, 1)}


def summarise(rows: List[Dict], out: pathlib.Path) -> None:
    """``open_loop_summary.md``: median [min, max] over seeds per system (``overrides.env``) and
    horizon (one table per number of steps scored)."""
    text = ""
    for steps in sorted({r["steps"] for r in rows}):
        scored, table = _sweep.cells(rows, steps=steps), []
        for system in sorted({r["system"] for r in scored}):
            for horizon in sorted({r["multistep_horizon"] for r in scored}):
                sel = _sweep.cells(scored, system=system, multistep_horizon=horizon)
                table.append([system, horizon, _common.median_range([r["open_loop_nmse"] for r in sel]),
                              _common.median_range([r["train_s"] for r in sel], "{:.0f}"),
                              _common.median_range([r["windows"] for r in sel], "{:.0f}")])
        header = ["system", "multistep_horizon", f"{steps}-step open-loop NMSE (elites)", "round (s)", "held-out windows"]
        text += ("\n" if text else "") + _common.markdown_table(header, table)
    (out / "open_loop_summary.md").write_text(text)
    print(text)


if __name__ == "__main__":
    _sweep.main("open_loop", measure)
