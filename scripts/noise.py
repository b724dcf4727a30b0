"""Probabilistic symbolic ensembles on a noisy CartPole: calibration against MBRL-lib's Gaussian MLP
ensemble, and stock PETS from a few random transitions.

Process noise of `measure.sigma` times each state dimension's one-step change (its standard
deviation over clean random-policy transitions, seed 999, the same in every job) is added to the
state after every step (`overrides.process_noise`); `measure.sigma=0` leaves the env as it is, for
an env whose observation is not its state (MuJoCo's), where the noise models then state the
model's own error. Part `nll` (`measure.part=nll`): for each noise
level, training size and seed, one PETS training round of the model (`dynamics_model=
symbolic_gaussian` and `gaussian_mlp_ensemble`) on random-policy transitions, scored on held-out
noisy transitions by the moment-matched Gaussian of the elites (mean of the means; mean of the
variances plus the variance of the means): the mean negative log-likelihood per dimension and the
share of next states inside the central 68 % interval (`noise_summary.md`). Part `pets`
(`measure.part=pets`): stock PETS (`pets.train`, as `mbrl-symbolic` runs it) from
`measure.pets_random` random transitions, one model update, one episode (`measure.pets_steps`),
with the probabilistic and the deterministic symbolic model (`noise_pets_summary.md`). The docs'
numbers come from one sweep per part into the same `measure.out`:

    .venv/bin/python scripts/noise.py -m measure.part=nll dynamics_model=symbolic_gaussian,gaussian_mlp_ensemble \
        measure.sigma=0.001,0.01,0.05 measure.size=200,2000 seed=0,1,2 [hydra/launcher=local]
    .venv/bin/python scripts/noise.py -m measure.part=pets dynamics_model=symbolic_gaussian,symbolic \
        measure.sigma=0.01 seed=0,1,2 [hydra/launcher=local]

Settings: scripts/conf/noise.yaml (`measure.*`, and any mbrl-symbolic key; its `overrides` train the
MLP to its best: up to 2000 epochs, patience 25, 10 % validation); rows and the summaries go to
`measure.out` (exp/noise), and a rerun skips the points already measured (scripts/_sweep.py).
"""
import csv
import os
import pathlib
from typing import Dict, List

import mbrl.algorithms.pets as pets
import numpy as np
import omegaconf
import torch

import _common
import _sweep
from mbrl_symbolic.config import validate
from mbrl_symbolic.envs import make_env

PARTS = ("nll", "pets")
MODEL_ORDER = ["symbolic_gaussian", "gaussian_mlp_ensemble", "symbolic"]  # the summaries' rows, others after


def process_noise(cfg: omegaconf.DictConfig, sigma: float) -> List[float]:
    """``overrides.process_noise`` for ``sigma`` times each dimension's clean one-step change (the
    env of ``cfg`` without process noise, ``measure.scale_n`` random transitions of seed 999)."""
    clean = _common.with_overrides(cfg, {"overrides.process_noise": None})
    data = _common.random_data(clean, cfg.measure.scale_n, 999)[3].get_all()
    scale = (data.next_obs - data.obs).std(axis=0)
    return [float(f"{sigma * s:.6g}") for s in scale]


def predictive(model, batch):
    """The elites' moment-matched Gaussian: mean and variance (B, out), and the targets."""
    method = model.model.propagation_method
    model.set_propagation_method(None)  # every member on every row: (E, B, out)
    try:
        (mean, logvar), target = model.get_output_and_targets(batch)
    finally:
        model.set_propagation_method(method)
    elites = list(getattr(model.model, "elite_models", None) or range(mean.shape[0]))
    mean, var = mean[elites].double(), logvar[elites].double().exp()
    return mean.mean(0), var.mean(0) + mean.var(0, unbiased=False), target.double()


def measure_nll(cfg: omegaconf.DictConfig, model_name: str, sigma: float) -> dict:
    m, seed = cfg.measure, cfg.seed
    np.random.seed(seed)
    torch.manual_seed(seed)
    env, _, _, buffer = _common.random_data(cfg, m.size, seed)
    test = _common.random_data(cfg, m.n_test, seed + 1000)[3].get_all()
    model = _common.build_model(cfg, env)
    train_s = _common.train_round(cfg, model, _common.build_trainer(cfg, model), buffer)
    mean, var, target = predictive(model, test)
    nll = 0.5 * (np.log(2 * np.pi) + torch.log(var) + (target - mean) ** 2 / var)
    inside = ((target - mean).abs() <= var.sqrt()).double()
    return {"part": "nll", "model": model_name, "sigma": sigma, "size": int(m.size), "seed": seed,
            "nll": float(nll.mean()), "coverage_68": float(inside.mean()), "train_s": round(train_s, 1),
            "nll_per_output": nll.mean(0).tolist(), "coverage_68_per_output": inside.mean(0).tolist()}


def measure_pets(cfg: omegaconf.DictConfig, model_name: str, sigma: float) -> dict:
    """Stock PETS in the job's run folder, as ``mbrl-symbolic`` runs it: the first episode's reward."""
    m = cfg.measure
    cfg = _common.with_overrides(cfg, {"algorithm.initial_exploration_steps": int(m.pets_random),
                            "overrides.freq_train_model": 1000, "overrides.num_steps": int(m.pets_steps)})
    env, term_fn, reward_fn = make_env(cfg)
    validate(cfg, env)
    np.random.seed(cfg.seed)
    torch.manual_seed(cfg.seed)
    work_dir = os.getcwd()  # the job's run folder (hydra.job.chdir)
    pets.train(env, term_fn, reward_fn, cfg, work_dir=work_dir)
    with open(pathlib.Path(work_dir) / "results.csv") as f:
        reward = float(next(csv.DictReader(f))["episode_reward"])
    return {"part": "pets", "model": model_name, "sigma": sigma, "random": int(m.pets_random),
            "steps": int(m.pets_steps), "seed": cfg.seed, "episode_reward": reward}


def measure(cfg: omegaconf.DictConfig) -> dict:
    part, sigma = cfg.measure.part, float(cfg.measure.sigma)
    if part not in PARTS:
        raise SystemExit(f"measure.part={part!r}: use one of {', '.join(PARTS)}")
    if sigma < 0:
        raise SystemExit(f"measure.sigma={sigma}: use 0 (the env as it is) or a positive noise level")
    if sigma > 0:  # 0: the env as it is, so any env (MuJoCo's included) and the noise models state the model's error
        cfg = _common.with_overrides(cfg, {"overrides.process_noise": process_noise(cfg, sigma)})
    model_name = _sweep.choice("dynamics_model")
    return (measure_nll if part == "nll" else measure_pets)(cfg, model_name, sigma)


def models(rows: List[Dict]) -> List[str]:
    names = {r["model"] for r in rows}
    return sorted(names, key=lambda n: (MODEL_ORDER.index(n) if n in MODEL_ORDER else len(MODEL_ORDER), n))


def summarise(rows: List[Dict], out: pathlib.Path) -> None:
    """``noise_summary.md`` (part nll: median [min, max] over seeds per sigma, size and model) and
    ``noise_pets_summary.md`` (part pets: the first episode's reward over seeds per model)."""
    nll = _sweep.cells(rows, part="nll")
    if nll:
        table = []
        for sigma in sorted({r["sigma"] for r in nll}):
            for n in sorted({r["size"] for r in nll}):
                for model_name in models(nll):
                    sel = _sweep.cells(nll, sigma=sigma, size=n, model=model_name)
                    table.append([sigma, n, model_name, _common.median_range([r["nll"] for r in sel], "{:.3f}"),
                                  _common.median_range([r["coverage_68"] for r in sel], "{:.3f}")])
        text = _common.markdown_table(["sigma", "transitions", "model", "held-out NLL per dimension",
                                       "share inside the central 68 % interval"], table)
        (out / "noise_summary.md").write_text(text)
        print(text)
    runs = _sweep.cells(rows, part="pets")
    if runs:
        table = []
        for model_name in models(runs):
            for sigma in sorted({r["sigma"] for r in runs}):
                for random in sorted({r["random"] for r in runs}):
                    sel = _sweep.cells(runs, model=model_name, sigma=sigma, random=random)
                    sel = sorted(sel, key=lambda r: r["seed"])
                    if sel:
                        print(model_name, [r["episode_reward"] for r in sel], flush=True)
                        table.append([model_name, sigma, random,
                                      _common.median_range([r["episode_reward"] for r in sel], "{:.0f}")])
        text = _common.markdown_table(["model", "sigma", "random transitions", "first episode's reward"], table)
        (out / "noise_pets_summary.md").write_text(text)
        print(text)


if __name__ == "__main__":
    _sweep.main("noise", measure)
