"""What a second training round costs once the first has found the laws: the symbolic model keeps
a law that still holds on the new rows (`dynamics_model.reuse.tolerance`) instead of searching
again, so on the same system a later round should cost a fraction of the first.

One job per seed: `measure.first` random transitions (env seeded with the job's seed), one PETS
training round as `pets.train` runs it (`train_model_and_save_model_and_data`), then
`measure.more` random transitions more (env seeded with seed + 1) and a second round on the whole
buffer. Rows: each round's wall seconds, their ratio, and how many of the member x output laws the
second round kept; the summary goes to `<measure.out>/second_round_summary.md`.

    .venv/bin/python scripts/second_round.py -m seed=0,1,2                  # the toy MDP
    .venv/bin/python scripts/second_round.py -m seed=0 overrides=pets_cartpole

Settings: scripts/conf/second_round.yaml (`measure.*`, and any mbrl-symbolic key).
"""
import pathlib
from typing import Any, Dict, List

import mbrl.planning
import mbrl.util.common
import omegaconf

import _common
import _sweep


def measure(cfg: omegaconf.DictConfig) -> Dict[str, Any]:
    m = cfg.measure
    env, _, _, buffer = _common.random_data(cfg, m.first, cfg.seed, capacity=m.first + m.more)
    model = _common.build_model(cfg, env)
    trainer = _common.build_trainer(cfg, model)
    work_dir = pathlib.Path.cwd()
    first = _common.train_round(cfg, model, trainer, buffer, work_dir)
    env.reset(seed=cfg.seed + 1)
    env.action_space.seed(cfg.seed + 1)
    mbrl.util.common.rollout_agent_trajectories(env, m.more, mbrl.planning.RandomAgent(env), {}, replay_buffer=buffer)
    second = _common.train_round(cfg, model, trainer, buffer, work_dir)
    kept = model.model.last_round.reused
    return {"env": str(cfg.overrides.env), "seed": int(cfg.seed), "first_s": round(first, 2),
            "second_s": round(second, 2), "ratio": round(second / first, 4),
            "kept": sum(map(sum, kept)), "laws": sum(map(len, kept))}


def summarise(rows: List[Dict[str, Any]], out: pathlib.Path) -> None:
    table = _common.markdown_table(
        ["env", "seed", "first round (s)", "second round (s)", "second / first", "laws kept"],
        [[r["env"], r["seed"], r["first_s"], r["second_s"], r["ratio"], f"{r['kept']} of {r['laws']}"]
         for r in sorted(rows, key=lambda r: (r["env"], r["seed"]))])
    _sweep.write_atomically(out / "second_round_summary.md", table)
    print(table)


if __name__ == "__main__":
    _sweep.main("second_round", measure)
