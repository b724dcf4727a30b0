"""Open-loop prediction error: constants fitted on one-step errors against constants fine-tuned on
k-step rollouts (`dynamics_model.multistep_horizon`).

For each environment, seed and horizon setting: one PETS training round of the symbolic model on
`--n` random-policy transitions, then open-loop rollouts of `--steps` steps from every window of
held-out random-policy trajectories that long, under the recorded actions. The score is each
elite's squared error per observation dimension over the steps, divided by the dimension's
variance, averaged (an NMSE over the rollout). Writes `<out>/open_loop.csv` and a summary.

    .venv/bin/python scripts/open_loop.py --envs pets_cartpole pets_inv_pendulum --seeds 0 1 2
"""
import argparse
import pathlib

import numpy as np
import torch

import _common
from mbrl_symbolic.evaluation import compile_expression
from mbrl_symbolic.fitting.multistep import rollout, windows

FIELDS = ["env", "seed", "multistep_horizon", "windows", "open_loop_nmse", "train_s"]


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=["pets_cartpole", "pets_inv_pendulum"])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--n", type=int, default=50, help="random training transitions")
    parser.add_argument("--steps", type=int, default=15, help="open-loop steps scored (and fine-tuned on)")
    parser.add_argument("--n-test", type=int, default=3000, help="held-out random transitions")
    parser.add_argument("--overrides", nargs="*", default=[], help="extra Hydra overrides for every run")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("exp/open_loop"))
    return parser.parse_args()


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
        outputs = ens.expressions()[m][: len(delta)]
        programs, offset = [], 0
        for expr in outputs:
            programs.append(compile_expression(expr, offset))
            offset += len(expr.constants)
        c = torch.tensor([v for e in outputs for v in e.constants], dtype=torch.float64)
        def guard(out: torch.Tensor) -> torch.Tensor:  # each step's outputs, as the planner sees them
            return ens.guard(torch.nn.functional.pad(out, (0, ens.out_size - len(delta))))[:, : len(delta)]

        with torch.no_grad():
            predicted = rollout(programs, c, start, actions, delta, guard)
        errors.append(float((((predicted - targets) ** 2) / scale).mean()))
    return len(start), float(np.mean(errors))


def main() -> None:
    args = parse_args()
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    csv_path = args.out / "open_loop.csv"
    done = {(r["env"], int(r["seed"]), int(r["multistep_horizon"])) for r in _common.read_rows(csv_path)}
    for env_name in args.envs:
        for seed in args.seeds:
            for horizon in (1, args.steps):
                if (env_name, seed, horizon) in done:
                    continue
                cfg = _common.compose([f"overrides={env_name}", "dynamics_model=symbolic", "device=cpu", f"seed={seed}",
                                       f"++overrides.symbolic_multistep_horizon={horizon}", *args.overrides])
                env, _, _, buffer = _common.random_data(cfg, args.n, seed)
                test = _common.random_data(cfg, args.n_test, seed + 1000)[3]
                model = _common.build_model(cfg, env)
                train_s = _common.train_round(cfg, model, _common.build_trainer(cfg, model), buffer)
                n_windows, nmse = score(model, test, args.steps)
                row = {"env": env_name, "seed": seed, "multistep_horizon": horizon, "windows": n_windows,
                       "open_loop_nmse": nmse, "train_s": round(train_s, 1)}
                _common.append_rows(csv_path, [row], FIELDS)
                print(row, flush=True)
    rows = _common.read_rows(csv_path)
    table = []
    for env_name in args.envs:
        for horizon in sorted({int(r["multistep_horizon"]) for r in rows}):
            sel = [r for r in rows if r["env"] == env_name and int(r["multistep_horizon"]) == horizon]
            table.append([env_name, horizon, _common.median_range([float(r["open_loop_nmse"]) for r in sel]),
                          _common.median_range([float(r["train_s"]) for r in sel], "{:.0f}"),
                          _common.median_range([float(r["windows"]) for r in sel], "{:.0f}")])
    text = _common.markdown_table(["env", "multistep_horizon", f"{args.steps}-step open-loop NMSE (elites)",
                                   "round (s)", "held-out windows"], table)
    (args.out / "open_loop_summary.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
