"""Does screening each output's inputs before its search make a round faster without losing accuracy?

Issue 21 asks to evaluate, not to assume, a per-output screen of which inputs matter. For one
environment (by default HalfCheetah-v4 through MBRL-lib's `pets_inv_pendulum` overrides), collect
`--transitions` random-policy transitions and `--eval` others; hold out the shell of the data as a
round does (`fitting.round.shell_split`); then, for every output, run the plugin's own search
(`fitting.fit_output`, the shipped regressor and selection) once on all inputs and once on the
inputs that scikit-learn's mutual-information estimate (`feature_selection.mutual_info_regression`)
keeps: those scoring at least `--keep` times the output's highest score. Prints, per output, the
inputs kept, each search's seconds and its NMSE on the evaluation rows; `--out` gets the CSV.

    .venv/bin/python scripts/input_screening.py [--keep 0.1] [--transitions 1000]
"""
import argparse
import pathlib
import time

import numpy as np
import sklearn.feature_selection
import torch

import _common
from mbrl_symbolic.fitting import FitSettings, fit_output
from mbrl_symbolic.fitting.output import mse
from mbrl_symbolic.fitting.round import shell_split


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--overrides", nargs="*", default=[
        "overrides=pets_inv_pendulum", "overrides.env=gym___HalfCheetah-v4", "overrides.term_fn=no_termination"])
    parser.add_argument("--transitions", type=int, default=1000)
    parser.add_argument("--eval", type=int, default=5000)
    parser.add_argument("--keep", type=float, default=0.1, help="kept: mutual information >= keep x the highest")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("exp/input_screening.csv"))
    return parser.parse_args()


def rows(cfg, n: int, seed: int):
    _, _, _, buffer = _common.random_data(cfg, n, seed)
    data = buffer.get_all()
    x = np.concatenate([data.obs, data.act], axis=1).astype(np.float64)
    y = np.concatenate([data.next_obs - data.obs, data.rewards[:, None]], axis=1).astype(np.float64)
    return x, y, data.obs.shape[1]


def main() -> None:
    args = parse_args()
    torch.set_num_threads(1)
    cfg = _common.compose([*args.overrides, "device=cpu", f"seed={args.seed}"])
    settings = FitSettings(regressor=cfg.dynamics_model.regressor, holdout="shell")
    print(f"torch threads 1, Operon n_threads {cfg.dynamics_model.regressor.n_threads}; {cfg.overrides.env}")
    x, y, n_obs = rows(cfg, args.transitions, args.seed)
    x_eval, y_eval, _ = rows(cfg, args.eval, args.seed + 12345)
    (inner,), shell = shell_split([(x, y)], 0.2, n_obs)
    table = []
    for o in range(y.shape[1]):
        target = inner[1][:, o]
        score = sklearn.feature_selection.mutual_info_regression(inner[0], target, random_state=args.seed)
        kept = np.flatnonzero(score >= args.keep * score.max())
        for label, columns in (("all", np.arange(x.shape[1])), ("screened", kept)):
            start = time.perf_counter()
            fit = fit_output(inner[0][:, columns], target, settings, args.seed, beyond=(shell[0][:, columns], shell[1][:, o]))
            seconds = time.perf_counter() - start
            nmse = mse(fit.expression, (x_eval[:, columns], y_eval[:, o])) / float(np.var(y_eval[:, o]))
            table.append({"output": o, "inputs": label, "kept": " ".join(map(str, columns)), "n_inputs": len(columns),
                          "seconds": round(seconds, 2), "eval_nmse": nmse})
            print(f"output {o:2d} {label:8s} {len(columns):2d} inputs  {seconds:6.1f} s  eval NMSE {nmse:.3g}", flush=True)
    for label in ("all", "screened"):
        picked = [r for r in table if r["inputs"] == label]
        print(f"{label}: {sum(r['seconds'] for r in picked):.1f} s in all, median eval NMSE "
              f"{np.median([r['eval_nmse'] for r in picked]):.3g}, inputs per output {np.mean([r['n_inputs'] for r in picked]):.1f}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    _common.append_rows(args.out, table, list(table[0]))


if __name__ == "__main__":
    main()
