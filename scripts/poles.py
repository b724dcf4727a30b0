"""Poles where the planner samples: `aq` instead of `div`, or `div` with pole rejection?

For each environment (`pets_cartpole`, `pets_inv_pendulum`), operator set and seed: one PETS
training round of the symbolic model on random-policy transitions, then (1) the held-out NMSE per
output on other random-policy transitions and (2) what the elites predict at uniform points of the
training inputs' box widened by half its width on each side (where CEM's samples go): the share of
predictions the guard had to clip or replace, and the largest prediction in units of the training
targets' range. Variants: `aq` (the default symbols), `div` with candidates whose divisor has a
zero in that box passed over (`pole_margin` 0.5, the default), and `div` without that check.

    .venv/bin/python scripts/poles.py --seeds 0 1 2
"""
import argparse
import pathlib

import numpy as np
import torch

import _common

VARIANTS = {
    "aq": ["++overrides.symbolic_allowed_symbols='add,sub,mul,aq,constant,variable,sin,cos'"],
    "div+rejection": ["++overrides.symbolic_allowed_symbols='add,sub,mul,div,constant,variable,sin,cos'"],
    "div": ["++overrides.symbolic_allowed_symbols='add,sub,mul,div,constant,variable,sin,cos'",
            "++overrides.symbolic_pole_margin=null"],
}
FIELDS = ["env", "variant", "seed", "train_s", "worst_output_nmse", "guarded_share", "max_over_range"]


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=["pets_cartpole", "pets_inv_pendulum"])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--n", type=int, default=200, help="random training transitions")
    parser.add_argument("--n-test", type=int, default=2000)
    parser.add_argument("--box-points", type=int, default=20_000)
    parser.add_argument("--overrides", nargs="*", default=[], help="extra Hydra overrides for every run")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("exp/poles"))
    return parser.parse_args()


def measure(args, env_name: str, variant: str, seed: int) -> dict:
    cfg = _common.compose([f"overrides={env_name}", "dynamics_model=symbolic", "device=cpu", f"seed={seed}",
                           *VARIANTS[variant], *args.overrides])
    env, _, _, buffer = _common.random_data(cfg, args.n, seed)
    test = _common.random_data(cfg, args.n_test, seed + 1000)[3].get_all()
    model = _common.build_model(cfg, env)
    train_s = _common.train_round(cfg, model, _common.build_trainer(cfg, model), buffer)
    with torch.no_grad():
        score, _ = model.eval_score(test)
        _, target = model._process_batch(test)
        nmse = (score[model.model.elite_models].mean(dim=(0, 1)) / target.var(dim=0)).numpy()
        data = buffer.get_all()
        x = np.concatenate([data.obs, data.act], axis=1)
        low, high = x.min(axis=0), x.max(axis=0)
        points = np.random.default_rng(seed).uniform(low - 0.5 * (high - low), high + 0.5 * (high - low),
                                                     (args.box_points, x.shape[1]))
        ens = model.model
        points = torch.tensor(points, dtype=torch.float32)
        raw = torch.stack([ens._evaluator.member(m, points, ens.constants) for m in ens.elite_models]).double()
        guarded = ens.guard(raw.clone())
        _, train_target = model._process_batch(data)
        width = (train_target.max(0).values - train_target.min(0).values).double()
    varies = (width > 0) & (target.var(dim=0) > 0)  # e.g. InvertedPendulum's reward is always 1
    return {"env": env_name, "variant": variant, "seed": seed, "train_s": round(train_s, 1),
            "worst_output_nmse": float(nmse[varies.numpy()].max()),
            "guarded_share": float((~torch.isclose(raw, guarded, rtol=1e-9, atol=0) | ~torch.isfinite(raw)).double()
                                   .mean()),
            "max_over_range": float((guarded.abs()[..., varies] / width[varies]).max())}


def main() -> None:
    args = parse_args()
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    csv_path = args.out / "poles.csv"
    done = {(r["env"], r["variant"], int(r["seed"])) for r in _common.read_rows(csv_path)}
    for env_name in args.envs:
        for variant in args.variants:
            for seed in args.seeds:
                if (env_name, variant, seed) not in done:
                    row = measure(args, env_name, variant, seed)
                    _common.append_rows(csv_path, [row], FIELDS)
                    print(row, flush=True)
    rows = _common.read_rows(csv_path)
    table = []
    for env_name in args.envs:
        for variant in args.variants:
            sel = [r for r in rows if r["env"] == env_name and r["variant"] == variant]
            table.append([env_name, variant, _common.median_range([float(r["worst_output_nmse"]) for r in sel]),
                          _common.median_range([float(r["guarded_share"]) for r in sel], "{:.1e}"),
                          _common.median_range([float(r["max_over_range"]) for r in sel], "{:.2g}"),
                          _common.median_range([float(r["train_s"]) for r in sel], "{:.0f}")])
    text = _common.markdown_table(["env", "variant", "worst output's held-out NMSE (elites)",
                                   "share of box predictions guarded", "largest |prediction| / target range",
                                   "round (s)"], table)
    (args.out / "poles_summary.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
