"""Probabilistic symbolic ensembles on a noisy CartPole: calibration against MBRL-lib's Gaussian MLP
ensemble, and stock PETS from a few random transitions.

Process noise of `sigma` times each state dimension's one-step change (its standard deviation
over clean random-policy transitions) is added to the state after every step
(`overrides.process_noise`). Part `nll`: for each noise level, training size and seed, one PETS
training round of `dynamics_model=symbolic_gaussian` and of `gaussian_mlp_ensemble` on
random-policy transitions, scored on held-out noisy transitions by the moment-matched Gaussian of
the elites (mean of the means; mean of the variances plus the variance of the means): the mean
negative log-likelihood per dimension and the share of next states inside the central 68 %
interval. Part `pets`: stock PETS (`mbrl-symbolic`) from `--pets-random` random transitions at
`--pets-sigma`, one model update, one episode (`--pets-steps`), with the probabilistic and the
deterministic symbolic model.

    .venv/bin/python scripts/noise.py --parts nll pets --seeds 0 1 2
"""
import argparse
import csv
import pathlib
import subprocess
import sys

import numpy as np
import torch

import _common

FIELDS = ["model", "sigma", "size", "seed", "nll", "coverage_68", "train_s"]
MODELS = {"symbolic_gaussian": [], "gaussian_mlp_ensemble": []}


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--parts", nargs="+", default=["nll", "pets"])
    parser.add_argument("--models", nargs="+", default=list(MODELS))
    parser.add_argument("--sigmas", type=float, nargs="+", default=[0.001, 0.01, 0.05])
    parser.add_argument("--sizes", type=int, nargs="+", default=[200, 2000])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--n-test", type=int, default=5000)
    parser.add_argument("--pets-sigma", type=float, default=0.01)
    parser.add_argument("--pets-random", type=int, default=50)
    parser.add_argument("--pets-steps", type=int, default=200, help="agent steps: one episode of pets_cartpole")
    parser.add_argument("--overrides", nargs="*", default=[
        "overrides.num_epochs_train_model=2000", "overrides.patience=25", "overrides.validation_ratio=0.1"],
        help="extra Hydra overrides for every model and PETS run (default: the MLP trained to its best)")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("exp/noise"))
    return parser.parse_args()


def noise_override(sigma: float) -> str:
    """``overrides.process_noise`` for ``sigma`` times each dimension's clean one-step change."""
    cfg = _common.compose(["overrides=pets_cartpole", "device=cpu"])
    data = _common.random_data(cfg, 2000, 999)[3].get_all()
    scale = (data.next_obs - data.obs).std(axis=0)
    return "++overrides.process_noise=[" + ",".join(f"{sigma * s:.6g}" for s in scale) + "]"


def predictive(model, batch):
    """The elites' moment-matched Gaussian: mean and variance (B, out), and the targets."""
    with torch.no_grad():
        model_in, target = model._process_batch(batch)
        mean, logvar = model.model.forward(model_in, use_propagation=False)
        elites = list(getattr(model.model, "elite_models", None) or range(mean.shape[0]))
        mean, var = mean[elites].double(), logvar[elites].double().exp()
    return mean.mean(0), var.mean(0) + mean.var(0, unbiased=False), target.double()


def measure(args, model_name: str, sigma: float, n: int, seed: int, noise: str) -> dict:
    cfg = _common.compose(["overrides=pets_cartpole", f"dynamics_model={model_name}", "device=cpu", f"seed={seed}", noise,
                           *MODELS[model_name], *args.overrides])
    np.random.seed(seed)
    torch.manual_seed(seed)
    env, _, _, buffer = _common.random_data(cfg, n, seed)
    test = _common.random_data(cfg, args.n_test, seed + 1000)[3].get_all()
    model = _common.build_model(cfg, env)
    train_s = _common.train_round(cfg, model, _common.build_trainer(cfg, model), buffer)
    mean, var, target = predictive(model, test)
    nll = 0.5 * (np.log(2 * np.pi) + torch.log(var) + (target - mean) ** 2 / var)
    inside = ((target - mean).abs() <= var.sqrt()).double()
    return {"model": model_name, "sigma": sigma, "size": n, "seed": seed, "nll": float(nll.mean()),
            "coverage_68": float(inside.mean()), "train_s": round(train_s, 1)}


def pets(args, noise: str, model_name: str, seed: int) -> float:
    root = args.out / "pets" / model_name / str(seed)
    cmd = [sys.executable, "-m", "mbrl_symbolic", f"root_dir={root}", "device=cpu", f"seed={seed}", "overrides=pets_cartpole",
           f"dynamics_model={model_name}", noise, f"algorithm.initial_exploration_steps={args.pets_random}",
           "overrides.freq_train_model=1000", f"overrides.num_steps={args.pets_steps}", *args.overrides]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    with open(sorted(root.rglob("results.csv"))[-1]) as f:
        return float(next(csv.DictReader(f))["episode_reward"])


def main() -> None:
    args = parse_args()
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    if "nll" in args.parts:
        csv_path = args.out / "noise.csv"
        done = {(r["model"], float(r["sigma"]), int(r["size"]), int(r["seed"])) for r in _common.read_rows(csv_path)}
        for sigma in args.sigmas:
            noise = noise_override(sigma)
            for n in args.sizes:
                for seed in args.seeds:
                    for model_name in args.models:
                        if (model_name, sigma, n, seed) not in done:
                            row = measure(args, model_name, sigma, n, seed, noise)
                            _common.append_rows(csv_path, [row], FIELDS)
                            print(row, flush=True)
        rows = _common.read_rows(csv_path)
        table = []
        for sigma in sorted({float(r["sigma"]) for r in rows}):
            for n in sorted({int(r["size"]) for r in rows}):
                for model_name in args.models:
                    sel = [r for r in rows if float(r["sigma"]) == sigma and int(r["size"]) == n and r["model"] == model_name]
                    table.append([sigma, n, model_name, _common.median_range([float(r["nll"]) for r in sel], "{:.3f}"),
                                  _common.median_range([float(r["coverage_68"]) for r in sel], "{:.3f}")])
        text = _common.markdown_table(["sigma", "transitions", "model", "held-out NLL per dimension",
                                       "share inside the central 68 % interval"], table)
        (args.out / "noise_summary.md").write_text(text)
        print(text)
    if "pets" in args.parts:
        noise = noise_override(args.pets_sigma)
        table = []
        for model_name in ("symbolic_gaussian", "symbolic"):
            rewards = [pets(args, noise, model_name, seed) for seed in args.seeds]
            print(model_name, rewards, flush=True)
            table.append([model_name, args.pets_sigma, args.pets_random, _common.median_range(rewards, "{:.0f}")])
        text = _common.markdown_table(["model", "sigma", "random transitions", "first episode's reward"], table)
        (args.out / "noise_pets_summary.md").write_text(text)
        print(text)


if __name__ == "__main__":
    main()
