"""Model error against training-set size on random-policy data (the paper's Fig. 5, on CartPole by default).

One job per model, training size and seed: collect `measure.size` random-policy transitions of the
environment of `overrides` (an MBRL-lib overrides file, `pets_cartpole` by default, with any of its
keys, such as `overrides.env=gym___Pendulum-v1`), build the model of `dynamics_model` (symbolic, mlp,
sindy, ...), train it with one PETS training round (MBRL-lib's ModelTrainer) and score it on a fixed
evaluation set of `measure.eval_size` random-policy transitions (seed `measure.eval_seed`). The
score is the MSE of the next-state prediction (= of the state delta) per observation dimension,
averaged over the elite members, and its mean over the dimensions (the paper's L). `spread_rank`
is how well the ensemble ranks its own errors there: per observation dimension, the Spearman
correlation between the elite members' spread (the standard deviation of their mean predictions)
and the absolute error of their mean, then the median over the dimensions (a dimension whose
spread is the same on every row ranks nothing and counts 0). The evaluation
set is collected once per environment into `measure.out` and read back by every later job, so all
jobs of a sweep, and of its resumed pieces, are scored on the same transitions. `measure.label`
replaces the model's name in the `model` column (e.g. for a budget variant of one model).
`model_error_spread_summary.md` tabulates `spread_rank` the same way.

The symbolic rows of docs/notes/results_log.md section 1 (the MLP rows: `dynamics_model=mlp measure.size=2000`,
and `measure.label=mlp_val0 overrides.validation_ratio=0`):

    .venv/bin/python scripts/model_error.py -m dynamics_model=symbolic measure.size=5,10,20,50,200 \
        seed=0,1,2 [hydra/launcher=local]

Settings: scripts/conf/model_error.yaml (`measure.*`, the MLP training of the paper under
`overrides:`, and any mbrl-symbolic key); rows, the summary (`model_error_summary.md`,
`model_error.png`) and the evaluation set go to `measure.out` (exp/model_error), and a rerun skips
the points already measured (scripts/_sweep.py; `scripts/aggregate.py measure.script=model_error
measure.folders=exp/model_error` rewrites the summary alone).
"""
import hashlib
import json
import math
import os
import pathlib
from typing import Dict, List

import numpy as np
import omegaconf
import scipy.stats
import torch

import mbrl.types

import _common
import _sweep
from mbrl_symbolic import SymbolicEnsemble
from mbrl_symbolic.variables import known_names

# The overrides keys the evaluation set's transitions depend on (the env factory's inputs).
ENV_KEYS = ("env", "env_cfg", "trial_length", "process_noise")


def plain(value):
    """A config value as plain Python (containers resolved), for hashing."""
    if isinstance(value, omegaconf.Container):
        return omegaconf.OmegaConf.to_container(value, resolve=True)
    return value


def save_buffer_atomically(buffer, folder: pathlib.Path) -> None:
    """``buffer.save(folder)`` through a temporary folder and ``os.replace``: two jobs that start at
    once both write whole files, and a reader never sees half of one."""
    tmp = folder / f".tmp-{os.getpid()}"
    tmp.mkdir(parents=True, exist_ok=True)
    buffer.save(tmp)
    os.replace(tmp / "replay_buffer.npz", folder / "replay_buffer.npz")
    tmp.rmdir()


def evaluation_set(cfg: omegaconf.DictConfig) -> mbrl.types.TransitionBatch:
    """The fixed evaluation transitions, collected once per environment and output folder so that
    every job (and every resumed piece of a sweep) is scored on the same ones."""
    m = cfg.measure
    env_settings = {k: plain(cfg.overrides.get(k)) for k in ENV_KEYS}
    key = hashlib.sha1(json.dumps(env_settings, sort_keys=True, default=str).encode()).hexdigest()[:8]
    name = "".join(c if c.isalnum() or c in "-_." else "_" for c in str(cfg.overrides.env))
    folder = _sweep.out_dir(cfg) / f"eval_set_{name}_{m.eval_size}_{m.eval_seed}_{key}"
    if (folder / "replay_buffer.npz").exists():
        _, _, _, buffer = _common.random_data(cfg, 0, m.eval_seed, capacity=m.eval_size)
        buffer.load(folder)
    else:
        _, _, _, buffer = _common.random_data(cfg, m.eval_size, m.eval_seed)
        save_buffer_atomically(buffer, folder)
    return buffer.get_all()


def obs_names(cfg: omegaconf.DictConfig, env) -> List[str]:
    names, _ = known_names(cfg.overrides.env)
    return names or [f"obs_{i}" for i in range(env.observation_space.shape[0])]


def spread_rank(means: np.ndarray, target: np.ndarray) -> float:
    """Median over dimensions of the Spearman correlation between the members' spread and the
    absolute error of their mean; ``means`` (E, B, d) per member, ``target`` (B, d)."""
    spread, error = means.std(axis=0), np.abs(means.mean(axis=0) - target)
    rhos = []
    for d in range(target.shape[1]):
        rho = scipy.stats.spearmanr(spread[:, d], error[:, d]).statistic if np.ptp(spread[:, d]) > 0 else 0.0
        rhos.append(0.0 if not np.isfinite(rho) else float(rho))
    return float(np.median(rhos))


def measure(cfg: omegaconf.DictConfig) -> dict:
    m, seed = cfg.measure, cfg.seed
    eval_batch = evaluation_set(cfg)
    np.random.seed(seed)
    torch.manual_seed(seed)
    env, _, _, buffer = _common.random_data(cfg, m.size, seed)
    model = _common.build_model(cfg, env)
    train_s = _common.train_round(cfg, model, _common.build_trainer(cfg, model), buffer)
    with torch.no_grad():
        score, _ = model.eval_score(eval_batch)  # (E, B, out): squared error per member
    score = score[..., : eval_batch.obs.shape[1]]  # the next state's dimensions (not a learned reward)
    elites = list(model.model.elite_models) if getattr(model.model, "elite_models", None) else list(range(len(model)))
    per_dim = score[elites].mean(dim=(0, 1)).double().cpu().numpy()
    obs_size = eval_batch.obs.shape[1]
    target = _common.model_targets(model, eval_batch)[..., :obs_size]
    x = _common.model_inputs(model, eval_batch.obs, eval_batch.act)
    with torch.no_grad():
        means = model.model.forward(x, use_propagation=False)[0]
    rank = spread_rank(means[elites][..., :obs_size].double().cpu().numpy(), target)
    # The symbolic model's laws without their residuals, on the same rows (NaN for other models).
    laws = {"mse_laws": math.nan, "residual_outputs": 0}
    if isinstance(model.model, SymbolicEnsemble):
        pred = model.model.predict(x.double(), residuals=False)[elites][..., :obs_size]
        laws = {"mse_laws": float(((pred - target) ** 2).mean()), "residual_outputs": model.model.residual_outputs()}
    return {"model": m.label or _sweep.choice("dynamics_model"), "size": int(m.size), "seed": int(seed), "mse": float(per_dim.mean()),
            **{f"mse_{n}": float(v) for n, v in zip(obs_names(cfg, env), per_dim)}, "train_s": round(train_s, 2),
            "spread_rank": rank, "elites": [int(e) for e in elites], **laws}


def summarise(rows: List[Dict], out: pathlib.Path) -> None:
    """``model_error.png`` and ``model_error_summary.md``: median [min, max] over seeds, per model and size."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # The symbolic model's laws alone, from the same fits, as a column of their own.
    rows = list(rows) + [dict(r, model=f"{r['model']} (laws alone)", mse=r["mse_laws"]) for r in rows
                         if r.get("mse_laws") is not None and math.isfinite(float(r["mse_laws"]))]
    models, sizes = sorted({r["model"] for r in rows}), sorted({int(r["size"]) for r in rows})

    def values(model, size):
        return [float(r["mse"]) for r in _sweep.cells(rows, model=model, size=size)]

    fig, ax = plt.subplots(figsize=(5, 3.6), dpi=90)
    for model in models:
        ns = [n for n in sizes if values(model, n)]
        ax.plot(ns, [np.median(values(model, n)) for n in ns], marker="o", label=f"{model} (median)")
        ax.fill_between(ns, [min(values(model, n)) for n in ns], [max(values(model, n)) for n in ns], alpha=0.2)
    ax.set(xscale="log", yscale="log", xlabel="training transitions (random policy)",
           ylabel="model error L (MSE, mean over dims)", title="model error (band: min-max over seeds)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "model_error.png")
    plt.close(fig)
    table = _common.markdown_table(["transitions", *models],
                                   [[n, *(_common.median_range(values(m, n)) for m in models)] for n in sizes])
    (out / "model_error_summary.md").write_text(table)
    ranked = [r for r in rows if "(laws alone)" not in r["model"] and r.get("spread_rank") not in (None, "")]
    if ranked:  # rows written before the spread was scored have none
        rank_models = sorted({r["model"] for r in ranked})
        spread = _common.markdown_table(["transitions", *rank_models], [
            [n, *(_common.median_range([float(r["spread_rank"]) for r in _sweep.cells(ranked, model=m, size=n)], "{:.2f}")
                  for m in rank_models)] for n in sizes])
        (out / "model_error_spread_summary.md").write_text(spread)
        table += "\nspread_rank (Spearman of the members' spread and the error of their mean):\n" + spread
    print(table + f"wrote {out / 'model_error.png'}")


if __name__ == "__main__":
    _sweep.main("model_error", measure)
