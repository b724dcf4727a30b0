"""Symbolic vs MLP world models on CartPole, side by side on this machine.

Both models come from the plugin's config (`dynamics_model=symbolic` and `dynamics_model=mlp`, with
`--env`'s overrides, `pets_cartpole` by default) and are trained, scored and planned with MBRL-lib's
components exactly as `mbrl.algorithms.pets.train` does (through scripts/_common.py). A third
model, `zero`, predicts no change at no cost: its planning time is CEM's own. Parts (`--parts`):

- `train`: one training round on n random-policy transitions, for each n of `--sizes`: wall time and
  per-dimension NMSE on `--n-test` held-out random-policy transitions;
- `plan`: wall time of one `TrajectoryOptimizerAgent.act` (CEM) per environment step, with the
  model of the smallest n, the models taking turns step by step;
- `throughput`: rows per second of `ModelEnv.step` (the planner's call) at planning batch sizes;
- `pets`: stock PETS (`mbrl-symbolic` console script, fresh process) for `--pets-steps` steps:
  total wall time and episode rewards.

Each part merges its results into `<out-dir>/bench.json`, so parts can run in separate calls
(`--parts train --sizes 5000`); the table printed at the end is built from that file
(`--parts table` prints only the table).

    .venv/bin/python scripts/bench.py --out-dir /tmp/bench                 # train, plan, throughput
    .venv/bin/python scripts/bench.py --out-dir /tmp/bench --parts pets
"""
import argparse
import csv
import json
import os
import pathlib
import platform
import subprocess
import sys
import time
from typing import Any, Dict, List, Tuple

import numpy as np
import torch

import mbrl_symbolic
import _common
from mbrl_symbolic.algebra import size


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out-dir", type=pathlib.Path, default=pathlib.Path("/tmp/mbrl_symbolic_bench"),
                   help="bench.json and run folders go here")
    p.add_argument("--parts", default="train,plan,throughput", help="comma list of train,plan,throughput,pets,table")
    p.add_argument("--models", default="symbolic,mlp,zero", help="dynamics_model options to compare (zero: no cost)")
    p.add_argument("--env", default="pets_cartpole", help="MBRL-lib overrides file (its planner settings are used)")
    p.add_argument("--sizes", default="200,1000,5000", help="training transitions per round")
    p.add_argument("--n-test", type=int, default=5000, help="held-out transitions for NMSE")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--torch-threads", type=int, default=1, help="torch.set_num_threads (and torch_num_threads)")
    p.add_argument("--operon-threads", type=int, default=2, help="dynamics_model.regressor.n_threads")
    p.add_argument("--mlp-epochs", type=int, default=2000,
                   help="training-round epochs (paper: up to 2000, patience 25); PETS keeps pets_cartpole's")
    p.add_argument("--plan-steps", type=int, default=10, help="timed environment steps of the planner")
    p.add_argument("--batch-sizes", default="350,7000", help="ModelEnv.step batch sizes (350 x 20 particles)")
    p.add_argument("--repeats", type=int, default=20, help="ModelEnv.step calls per batch size")
    p.add_argument("--pets-steps", type=int, default=400, help="environment steps of the PETS run")
    p.add_argument("--override", action="append", default=[], help="extra Hydra override for every model")
    p.add_argument("--tiny", action="store_true", help="seconds-long smoke configuration (CI)")
    args = p.parse_args()
    if args.tiny:
        args.sizes, args.n_test, args.plan_steps, args.batch_sizes, args.repeats = "40", 200, 2, "63", 2
        args.pets_steps, args.mlp_epochs, args.operon_threads = 6, 3, 1
        if "pets" not in args.parts:
            args.parts += ",pets"
    args.models, args.parts = args.models.split(","), args.parts.split(",")
    args.sizes = [int(n) for n in args.sizes.split(",")]
    return args


def overrides(args: argparse.Namespace, model: str) -> List[str]:
    """The paper's CartPole settings (7 members, CEM population 350, horizon 15, 5 iterations, 20
    particles) as pets_cartpole ships them. Its 5 elites stay: the paper's 3 cannot run with
    MBRL-lib's GaussianMLP, whose random_model propagation needs the batch (350 x 20) to be a
    multiple of the number of elites."""
    common = [f"overrides={args.env}", "device=cpu", f"seed={args.seed}", f"torch_num_threads={args.torch_threads}",
              "algorithm.num_particles=20", f"dynamics_model={'symbolic' if model == 'zero' else model}"]
    per_model = {"symbolic": [f"dynamics_model.regressor.n_threads={args.operon_threads}"], "mlp": [],
                 "zero": []}[model]
    if args.tiny:
        common += ["overrides.cem_population_size=20", "overrides.planning_horizon=3", "overrides.cem_num_iters=1",
                   "algorithm.num_particles=3", "overrides.trial_length=6", "overrides.num_elites=3",
                   "dynamics_model.ensemble_size=3"]
        per_model += {"symbolic": ["dynamics_model.regressor.population_size=40",
                                   "dynamics_model.regressor.generations=10",
                                   "dynamics_model.regressor.max_evaluations=2000"],
                      "mlp": ["dynamics_model.hid_size=16"], "zero": []}[model]
    return [*common, *per_model, *args.override]


def nmse(model, batch) -> Dict[str, List[float]]:
    """Per-dimension NMSE of every member on held-out transitions (squared error / target variance)."""
    with torch.no_grad():
        score, _ = model.eval_score(batch)  # (E, B, out), MBRL-lib's own scoring
    target = _common.model_targets(model, batch)  # (B, out)
    per_member = score.double().mean(dim=1).cpu().numpy() / target.var(axis=0)  # (E, out)
    elites = list(getattr(model.model, "elite_models", None) or range(len(per_member)))
    return {"elites_max": per_member[elites].max(axis=0).tolist(), "all_max": per_member.max(axis=0).tolist(),
            "elites_median": np.median(per_member[elites], axis=0).tolist()}


def merge(args: argparse.Namespace, section: str, key: str, value: Any) -> None:
    path = args.out_dir / "bench.json"
    data = json.loads(path.read_text()) if path.exists() else {}
    data.setdefault(section, {}).setdefault(key, {}).update(value)
    data["settings"] = {
        "machine": f"{platform.node()} {platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "python": platform.python_version(), "torch": torch.__version__, "torch_num_threads": torch.get_num_threads(),
        "operon_n_threads": args.operon_threads, "overrides": {m: overrides(args, m) for m in args.models},
        "mlp_epochs_train_round": args.mlp_epochs, "n_test": args.n_test, "tiny": args.tiny,
    }
    command = " ".join(sys.argv)
    data["commands"] = data.get("commands", []) + ([command] if command not in data.get("commands", []) else [])
    path.write_text(json.dumps(data, indent=2))


def time_planning(args, planners: Dict[str, Tuple[Any, Any]]) -> Dict[str, Dict[str, Any]]:
    """Median wall time of one ``agent.act`` per model, ``planners[name] = (env, agent)``. The
    models take turns, one timed step each, so the VM's drift in speed (the floor moved from 63 to
    112 ms per step within minutes here) falls on all of them alike and their ratio holds."""
    obs = {}
    for name, (env, agent) in planners.items():
        obs[name], _ = env.reset(seed=args.seed)
        agent.reset()
        agent.act(obs[name])  # warm-up: first-call allocations and traces
    times: Dict[str, List[float]] = {name: [] for name in planners}
    for _ in range(args.plan_steps):
        for name, (env, agent) in planners.items():
            start = time.perf_counter()
            action = agent.act(obs[name])
            times[name].append(time.perf_counter() - start)
            obs[name], _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                obs[name], _ = env.reset()
    return {name: {"step_s_median": float(np.median(t)), "step_s_mean": float(np.mean(t)), "steps": len(t)}
            for name, t in times.items()}


def time_model_env(args, env, model_env, obs) -> Dict[str, float]:
    rows = {}
    for batch in [int(b) for b in args.batch_sizes.split(",")]:
        actions = torch.rand(batch, *env.action_space.shape) * 2 - 1
        state = model_env.reset(np.tile(obs, (batch, 1)), return_as_np=False)
        model_env.step(actions, state, sample=True)
        start = time.perf_counter()
        for _ in range(args.repeats):
            model_env.step(actions, state, sample=True)
        rows[str(batch)] = batch * args.repeats / (time.perf_counter() - start)
    return rows


def part_train_plan_throughput(args: argparse.Namespace) -> None:
    planners: Dict[str, Tuple[Any, Any]] = {}
    fits: Dict[str, Tuple[Any, int, float]] = {}
    for model_name in args.models:
        cfg = _common.compose([*overrides(args, model_name), f"overrides.num_epochs_train_model={args.mlp_epochs}"])
        _, _, _, test = _common.random_data(cfg, args.n_test, args.seed + 1000)
        test = test.get_all()
        for n in args.sizes:
            env, term_fn, reward_fn, buffer = _common.random_data(cfg, n, args.seed)
            np.random.seed(cfg.seed)
            torch.manual_seed(cfg.seed)
            model = _common.zero_cost_model(cfg, env) if model_name == "zero" else _common.build_model(cfg, env)
            work_dir = args.out_dir / f"round_{model_name}_{n}"
            work_dir.mkdir(parents=True, exist_ok=True)
            wall = _common.train_round(cfg, model, _common.build_trainer(cfg, model), buffer, work_dir)
            entry: Dict[str, Any] = {"wall_s": wall, "nmse": nmse(model, test)}
            if model_name == "symbolic":
                entry["equations_best_elite"] = [f"{e.lhs} = {e.rhs}" for e in model.model.equations(digits=4)]
                entry["fit_seconds"] = model.model.last_round.fit_seconds
                entry["nodes_best_elite"] = [size(e) for e in model.model.expressions()[model.model.elite_models[0]]]
            print(f"[train] {model_name} n={n}: {wall:.2f} s, NMSE elites max {entry['nmse']['elites_max']}", flush=True)
            if "train" in args.parts and model_name != "zero":
                merge(args, "train", model_name, {str(n): entry})
            if n != min(args.sizes):
                continue
            model_env, agent = _common.build_agent(cfg, env, model, term_fn, reward_fn)
            if "plan" in args.parts:
                planners[model_name] = (env, agent)
                fits[model_name] = (model, n, wall)
            if "throughput" in args.parts:
                rows = time_model_env(args, env, model_env, test.obs[0])
                merge(args, "throughput", model_name, rows)
                print(f"[throughput] {model_name}: " + ", ".join(f"B={b}: {v:.3g} rows/s" for b, v in rows.items()))
    if planners:
        for model_name, plan in time_planning(args, planners).items():
            model, n, wall = fits[model_name]
            plan["trained_on"] = n
            build = getattr(getattr(model.model, "evaluator", None), "build_seconds", None)
            if build is not None:  # the compiled planner path's build, against this round's fit
                plan.update(build_s=build, build_over_fit=build / wall)
            merge(args, "plan", model_name, plan)
            print(f"[plan] {model_name}: {plan['step_s_median'] * 1e3:.1f} ms per step (median)", flush=True)


def part_pets(args: argparse.Namespace) -> None:
    for model_name in [m for m in args.models if m != "zero"]:
        root = args.out_dir / f"pets_{model_name}"
        cmd = [sys.executable, "-m", "mbrl_symbolic", f"root_dir={root}", *overrides(args, model_name),
               f"overrides.num_steps={args.pets_steps}"]
        start = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - start
        if proc.returncode != 0:
            raise RuntimeError(f"PETS run failed ({' '.join(cmd)}):\n{proc.stderr[-3000:]}")
        with open(sorted(root.rglob("results.csv"))[-1]) as f:
            rewards = [float(r["episode_reward"]) for r in csv.DictReader(f)]
        merge(args, "pets", model_name, {"wall_s": wall, "steps": args.pets_steps, "episode_rewards": rewards,
                                         "command": " ".join(cmd[1:])})
        print(f"[pets] {model_name}: {wall:.1f} s, episode rewards {rewards}", flush=True)


def table(args: argparse.Namespace) -> str:
    data = json.loads((args.out_dir / "bench.json").read_text())
    s = data["settings"]

    def get(section, model, *keys):
        value = data.get(section, {}).get(model)
        for k in keys:
            value = value.get(k) if isinstance(value, dict) else None
        return value

    def row(name, section, *keys, fmt=lambda v: f"{v:.3g}"):
        values = {m: get(section, m, *keys) for m in ("symbolic", "mlp", "zero")}
        sym = values["symbolic"]
        ratios = [f"{sym / values[m]:.3g}" if sym is not None and values[m] else "-" for m in ("mlp", "zero")]
        return [name, *(fmt(v) if v is not None else "-" for v in values.values()), *ratios]

    rows = []
    for n in sorted({int(k) for m in data.get("train", {}).values() for k in m}):
        rows.append(row(f"training round, n={n} (s)", "train", str(n), "wall_s", fmt=lambda v: f"{v:.2f}"))
        nm = [get("train", m, str(n), "nmse", "elites_max") for m in ("symbolic", "mlp")]
        rows.append([f"NMSE per dim (worst elite), n={n}",
                     *(", ".join(f"{v:.1e}" for v in x) if x else "-" for x in nm), "", "", ""])
    rows.append(row("planning step (s, median)", "plan", "step_s_median", fmt=lambda v: f"{v:.4f}"))
    for b in sorted({int(k) for m in data.get("throughput", {}).values() for k in m}):
        rows.append(row(f"ModelEnv.step rows/s, B={b}", "throughput", str(b)))
    steps = get("pets", "symbolic", "steps") or get("pets", "mlp", "steps") or args.pets_steps
    rows.append(row(f"stock PETS, {steps} steps, total wall (s)", "pets", "wall_s", fmt=lambda v: f"{v:.1f}"))
    text = (f"machine: {s['machine']}; python {s['python']}, torch {s['torch']}; torch threads "
            f"{s['torch_num_threads']}, Operon n_threads {s['operon_n_threads']}\n\n"
            + _common.markdown_table(["measure", "symbolic", "mlp", "zero-cost", "symbolic / mlp", "symbolic / zero"],
                                     rows))
    if get("plan", "symbolic", "build_s") is not None:
        text += (f"\ncompiled planner path: built in {get('plan', 'symbolic', 'build_s'):.3f} s, "
                 f"{100 * get('plan', 'symbolic', 'build_over_fit'):.1f} % of that round's fit\n")
    for m in ("symbolic", "mlp"):
        if get("pets", m, "episode_rewards"):
            text += f"\nPETS {m} episode rewards: {get('pets', m, 'episode_rewards')}\n"
    return text


def main() -> None:
    args = parse_args()
    torch.set_num_threads(args.torch_threads)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    print(f"mbrl_symbolic {mbrl_symbolic.__file__}; torch threads {torch.get_num_threads()}; "
          f"Operon n_threads {args.operon_threads}; parts {args.parts}; sizes {args.sizes}", flush=True)
    if {"train", "plan", "throughput"} & set(args.parts):
        part_train_plan_throughput(args)
    if "pets" in args.parts:
        part_pets(args)
    print(table(args))
    print(f"wrote {args.out_dir / 'bench.json'}")


if __name__ == "__main__":
    main()
