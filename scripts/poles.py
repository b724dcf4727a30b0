"""Poles where the planner samples: `aq` instead of `div`, or `div` with pole rejection?

For each environment (`pets_cartpole`, `pets_inv_pendulum`), operator set and seed: one PETS
training round of the symbolic model on random-policy transitions, then (1) the held-out NMSE per
output on other random-policy transitions and (2) what the elites predict at uniform points of the
training inputs' box widened by half its width on each side (where CEM's samples go): the share of
predictions the guard had to clip or replace, and the largest prediction in units of the training
targets' range. Variants: `aq` (the default symbols), `div` with candidates whose divisor has a
zero in that box passed over (`pole_margin` 0.5, the default), and `div` without that check.

    .venv/bin/python scripts/poles.py -m overrides=pets_cartpole,pets_inv_pendulum \
        measure.variant=aq,div+rejection,div seed=0,1,2 [hydra/launcher=local]

Settings: scripts/conf/poles.yaml (`measure.*`, and any mbrl-symbolic key); rows and the summary
go to `measure.out` (exp/poles), and a rerun skips the points already measured (scripts/_sweep.py).
"""
import pathlib
from typing import Dict, List

import numpy as np
import omegaconf
import torch

import _common
import _sweep

SYMBOLS = "dynamics_model.regressor.allowed_symbols"
VARIANTS = {
    "aq": {SYMBOLS: "add,sub,mul,aq,constant,variable,sin,cos"},
    "div+rejection": {SYMBOLS: "add,sub,mul,div,constant,variable,sin,cos"},
    "div": {SYMBOLS: "add,sub,mul,div,constant,variable,sin,cos", "dynamics_model.selection.pole_margin": None},
}


def measure(cfg: omegaconf.DictConfig) -> dict:
    m, seed = cfg.measure, cfg.seed
    if m.variant not in VARIANTS:
        raise SystemExit(f"measure.variant={m.variant!r}: use one of {', '.join(VARIANTS)}")
    cfg = _common.with_overrides(cfg, VARIANTS[m.variant])
    env, _, _, buffer = _common.random_data(cfg, m.n, seed)
    test = _common.random_data(cfg, m.n_test, seed + 1000)[3].get_all()
    model = _common.build_model(cfg, env)
    train_s = _common.train_round(cfg, model, _common.build_trainer(cfg, model), buffer)
    ens = model.model
    with torch.no_grad():
        score, _ = model.eval_score(test)
    target = _common.model_targets(model, test)  # (B, out)
    nmse = score[ens.elite_models].double().mean(dim=(0, 1)).numpy() / target.var(axis=0, ddof=1)
    data = buffer.get_all()
    x = np.concatenate([data.obs, data.act], axis=1)
    low, high = x.min(axis=0), x.max(axis=0)
    points = np.random.default_rng(seed).uniform(low - 0.5 * (high - low), high + 0.5 * (high - low),
                                                 (m.box_points, x.shape[1]))
    raw = ens.predict(points, clip=False)[ens.elite_models]  # (elites, points, out), the expressions' own values
    guarded = ens.predict(points)[ens.elite_models]  # what the planner gets
    train_target = _common.model_targets(model, data)
    width = train_target.max(axis=0) - train_target.min(axis=0)
    varies = (width > 0) & (target.var(axis=0) > 0)  # e.g. InvertedPendulum's reward is always 1
    return {"env": cfg.overrides.env, "variant": m.variant, "seed": seed, "train_s": round(train_s, 1),
            "worst_output_nmse": float(nmse[varies].max()),
            "guarded_share": float((~np.isclose(raw, guarded, rtol=1e-9, atol=0) | ~np.isfinite(raw)).mean()),
            "max_over_range": float((np.abs(guarded)[..., varies] / width[varies]).max())}


def summarise(rows: List[Dict], out: pathlib.Path) -> None:
    """``poles_summary.md``: median [min, max] over seeds per environment and variant."""
    table = []
    for env_name in sorted({r["env"] for r in rows}):
        for variant in [v for v in VARIANTS if _sweep.cells(rows, env=env_name, variant=v)]:
            sel = _sweep.cells(rows, env=env_name, variant=variant)
            table.append([env_name, variant, _common.median_range([r["worst_output_nmse"] for r in sel]),
                          _common.median_range([r["guarded_share"] for r in sel], "{:.1e}"),
                          _common.median_range([r["max_over_range"] for r in sel], "{:.2g}"),
                          _common.median_range([r["train_s"] for r in sel], "{:.0f}")])
    text = _common.markdown_table(["env", "variant", "worst output's held-out NMSE (elites)",
                                   "share of box predictions guarded", "largest |prediction| / target range",
                                   "round (s)"], table)
    (out / "poles_summary.md").write_text(text)
    print(text)


if __name__ == "__main__":
    _sweep.main("poles", measure)
