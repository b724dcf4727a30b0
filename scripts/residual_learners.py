"""Residual learners compared on the same laws and rows: the model error L of the laws alone and of the
laws plus each learner's residuals.

One job per seed: `measure.size` random-policy transitions of the `overrides` env
(`pets_inv_pendulum`'s by default; `overrides.env=gym___<env>` for another), the symbolic model's laws fitted on all of them (every member on
the same rows, residuals off), then each learner of `measure.learners` trained on what the laws leave:
- `mlp`: the learner of `dynamics_model.residual` (the shipped `mbrl_symbolic.residuals.MLPLearner`
  unless overridden, e.g. `dynamics_model.residual.hid_sizes=[32]`), judged per output on held-out rows
  (`fit_residuals`), as a model round does, with the network width the held-out rows chose;
- `trees`: scikit-learn's `HistGradientBoostingRegressor`, one per member and output, on every output
  (its own early stopping on a tenth of the rows), the well-kept alternative.
L is the mean squared one-step error of the next observation over the elites, on `measure.eval_size`
random-policy transitions (seed `measure.eval_seed`), as scripts/model_error.py scores it. The seconds
are each learner's training time on this machine's torch threads (`torch_num_threads`).

    .venv/bin/python scripts/residual_learners.py -m seed=0 overrides.term_fn=no_termination \
        overrides.env=gym___InvertedDoublePendulum-v4,gym___HalfCheetah-v4

Rows and `residual_learners_summary.md` go to `measure.out`.
"""
import time
from typing import Dict, List

import numpy as np
import omegaconf
import torch

import _common
import _sweep
from mbrl_symbolic.residuals import build_learner, fit_residuals


def trees(inputs: List[np.ndarray], left: List[np.ndarray], x: np.ndarray, seed: int) -> np.ndarray:
    from sklearn.ensemble import HistGradientBoostingRegressor

    return np.stack([np.stack([HistGradientBoostingRegressor(random_state=seed).fit(xm, rm[:, o]).predict(x)
                               for o in range(rm.shape[1])], axis=1) for xm, rm in zip(inputs, left)])


def measure(cfg: omegaconf.DictConfig) -> List[Dict]:
    m, seed = cfg.measure, int(cfg.seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    env, _, _, buffer = _common.random_data(cfg, m.size, seed)
    _, _, _, evaluation = _common.random_data(cfg, m.eval_size, m.eval_seed)
    laws_cfg = _common.with_overrides(cfg, {"dynamics_model.residual": None})
    wrapper = _common.build_model(laws_cfg, env)
    model = wrapper.model
    batch = buffer.get_all()
    x = _common.model_inputs(wrapper, batch.obs, batch.act).double().numpy()
    y = _common.model_targets(wrapper, batch)
    model.fit(x, y)  # every member on all rows: the learners see the same rows
    evaluation = evaluation.get_all()
    x_eval = _common.model_inputs(wrapper, evaluation.obs, evaluation.act).double()
    target = _common.model_targets(wrapper, evaluation)[..., : evaluation.obs.shape[1]]
    obs = target.shape[1]
    laws_eval = model.predict(x_eval)
    laws_rows = model.predict(x)
    elites = model.elite_models

    def score(pred: np.ndarray) -> float:
        return float(((pred[elites][..., :obs] - target) ** 2).mean())

    env_name = str(cfg.overrides.env)
    rows = [{"env": env_name, "seed": seed, "learner": "laws alone", "width": "-", "L": score(laws_eval), "train_s": 0.0,
             "outputs": 0}]
    members = len(laws_rows)
    for learner in m.learners:
        start = time.perf_counter()
        width = "-"
        if learner == "mlp":
            shipped = build_learner(cfg.dynamics_model.residual)
            residuals = fit_residuals(shipped, [x] * members, [y] * members, list(laws_rows), seed,
                                      torch.device("cpu"))
            width = "-" if residuals is None else int(residuals.function.weights[0].shape[-1])
            with torch.no_grad():
                add = 0 if residuals is None else np.stack([residuals.member(e, x_eval).numpy()
                                                             for e in range(members)])
            kept = 0 if residuals is None else int(residuals.keep.sum())
        elif learner == "trees":
            add = trees([x] * members, [y - p for p in laws_rows], x_eval.numpy(), seed)
            kept = add.shape[0] * add.shape[2]
        else:
            raise ValueError(f"measure.learners: unknown learner {learner!r} (mlp, trees)")
        rows.append({"env": env_name, "seed": seed, "learner": learner, "width": width, "L": score(laws_eval + add),
                     "train_s": round(time.perf_counter() - start, 1), "outputs": kept})
    return rows


def summarise(rows: List[Dict], out) -> None:
    table = _common.markdown_table(
        ["env", "seed", "learner", "network width", "L", "member outputs with a residual", "training s"],
        [[r["env"], r["seed"], r["learner"], r.get("width", "-"), f"{r['L']:.3g}", r["outputs"], r["train_s"]]
         for r in rows])
    (out / "residual_learners_summary.md").write_text(table)
    print(table)


if __name__ == "__main__":
    _sweep.main("residual_learners", measure)
