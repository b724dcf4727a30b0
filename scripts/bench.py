"""Symbolic vs MLP world models on CartPole, side by side on this machine.

Both models are built by Hydra composition of the plugin's config (``dynamics_model=symbolic``
and ``dynamics_model=mlp``, ``overrides=pets_cartpole``) and trained, evaluated and planned with
exactly MBRL-lib's components, as ``mbrl.algorithms.pets.train`` does. Parts (``--parts``):

- ``train``: one training round (``train_model_and_save_model_and_data``) on n random-policy
  transitions, for each n of ``--sizes``: wall time and per-dimension NMSE on ``--n-test``
  held-out random-policy transitions;
- ``plan``: wall time of one ``TrajectoryOptimizerAgent.act`` (CEM) per environment step, with the
  model of the smallest n;
- ``throughput``: rows per second of ``ModelEnv.step`` (the planner's call) at planning batch sizes;
- ``pets``: stock PETS (``mbrl-symbolic`` console script, fresh process) for ``--pets-steps``
  steps: total wall time and episode rewards.

Each part merges its results into ``<out-dir>/bench.json``, so parts can run in separate calls
(``--parts train --sizes 5000``); the table printed at the end is built from that file.

Example: ``.venv/bin/python scripts/bench.py --out-dir /tmp/bench`` (everything but PETS), then
``.venv/bin/python scripts/bench.py --out-dir /tmp/bench --parts pets``.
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
from typing import Any, Dict, List

import warnings

import hydra
import numpy as np
import omegaconf
import torch

import mbrl.models
import mbrl.planning
import mbrl.util.common

import mbrl_symbolic
from mbrl_symbolic.config import register_resolvers


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out-dir", default="/tmp/mbrl_symbolic_bench", help="bench.json and run folders go here")
    p.add_argument("--parts", default="train,plan,throughput", help="comma list of train,plan,throughput,pets (table: only print bench.json's table)")
    p.add_argument("--models", default="symbolic,mlp", help="dynamics_model options to compare")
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
    return p.parse_args()


args = parse_args()
# Hydra's notes on version_base and MBRL-lib's `# @package _group_` headers would bury the output.
warnings.filterwarnings("ignore", message=r"\s*version_base")
warnings.filterwarnings("ignore", message=r".*package header")
if args.tiny:
    args.sizes, args.n_test, args.plan_steps, args.batch_sizes, args.repeats = "40", 200, 2, "63", 2
    args.pets_steps, args.mlp_epochs, args.operon_threads = 6, 3, 1
    if "pets" not in args.parts:
        args.parts += ",pets"

# The paper's CartPole settings (7 members, CEM population 350, horizon 15, 5 iterations, 20
# particles), as pets_cartpole ships them. Its 5 elites stay: the paper's 3 cannot run with
# MBRL-lib's GaussianMLP, whose random_model propagation needs the batch (350 x 20) to be a
# multiple of the number of elites.
COMMON = ["overrides=pets_cartpole", "device=cpu", f"seed={args.seed}",
          f"torch_num_threads={args.torch_threads}", "algorithm.num_particles=20", *args.override]
PER_MODEL = {"symbolic": [f"dynamics_model.regressor.n_threads={args.operon_threads}"]}
if args.tiny:
    COMMON += ["overrides.cem_population_size=20", "overrides.planning_horizon=3", "overrides.cem_num_iters=1",
               "algorithm.num_particles=3", "overrides.trial_length=6", "overrides.num_elites=3"]
    PER_MODEL["symbolic"] += ["dynamics_model.regressor.population_size=40", "dynamics_model.regressor.generations=10",
                              "dynamics_model.regressor.max_evaluations=2000", "dynamics_model.ensemble_size=3"]
    PER_MODEL["mlp"] = ["dynamics_model.ensemble_size=3", "dynamics_model.hid_size=16"]

torch.set_num_threads(args.torch_threads)
out_dir = pathlib.Path(args.out_dir)
out_dir.mkdir(parents=True, exist_ok=True)
result_path = out_dir / "bench.json"
models = args.models.split(",")
sizes = [int(n) for n in args.sizes.split(",")]
parts = args.parts.split(",")
register_resolvers()


def compose(model: str, *extra: str) -> omegaconf.DictConfig:
    with hydra.initialize(version_base="1.1", config_path=None):
        return hydra.compose("mbrl_symbolic", overrides=[*COMMON, f"dynamics_model={model}",
                                                          *PER_MODEL.get(model, []), *extra])


def random_buffer(cfg: omegaconf.DictConfig, env, n: int, seed: int) -> mbrl.util.ReplayBuffer:
    """n transitions of the random policy PETS explores with, in a buffer built as PETS builds it."""
    dtype = np.double if cfg.algorithm.get("normalize_double_precision", False) else np.float32
    buffer = mbrl.util.common.create_replay_buffer(
        cfg, env.observation_space.shape, env.action_space.shape, rng=np.random.default_rng(seed),
        obs_type=dtype, action_type=dtype, reward_type=dtype)
    env.action_space.seed(seed)
    mbrl.util.common.rollout_agent_trajectories(env, n, mbrl.planning.RandomAgent(env), {},
                                                replay_buffer=buffer, seed=seed)
    return buffer


def nmse(model: mbrl.models.OneDTransitionRewardModel, batch) -> Dict[str, List[float]]:
    """Per-dimension NMSE of every member on held-out transitions (squared error / target var)."""
    with torch.no_grad():
        score, _ = model.eval_score(batch)  # (E, B, out), MBRL-lib's own scoring
        _, target = model._process_batch(batch)  # the wrapper's own (input, target) split
    var = target.var(dim=0, unbiased=False).to(score.dtype)
    per_member = (score.mean(dim=1) / var).cpu().numpy()  # (E, out)
    elites = list(getattr(model.model, "elite_models", None) or range(len(per_member)))
    return {"elites_max": per_member[elites].max(axis=0).tolist(), "all_max": per_member.max(axis=0).tolist(),
            "elites_median": np.median(per_member[elites], axis=0).tolist()}


def merge(section: str, key: str, value: Any):
    data = json.loads(result_path.read_text()) if result_path.exists() else {}
    data.setdefault(section, {}).setdefault(key, {}).update(value)
    data["settings"] = settings()
    command = data["settings"].pop("command")
    data["commands"] = data.get("commands", []) + ([command] if command not in data.get("commands", []) else [])
    result_path.write_text(json.dumps(data, indent=2))


def settings() -> Dict[str, Any]:
    return {
        "machine": f"{platform.node()} {platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "python": platform.python_version(), "torch": torch.__version__,
        "torch_num_threads": torch.get_num_threads(), "operon_n_threads": args.operon_threads,
        "common_overrides": COMMON, "per_model_overrides": PER_MODEL, "mlp_epochs_train_round": args.mlp_epochs,
        "n_test": args.n_test, "tiny": args.tiny, "command": " ".join(sys.argv),
    }


def trained(model: str, n: int, work_dir: pathlib.Path):
    """One PETS training round on n random transitions; returns (cfg, env, wrapper, wall seconds)."""
    cfg = compose(model, f"++algorithm.dataset_size={max(n, args.n_test)}",
                  f"overrides.num_epochs_train_model={args.mlp_epochs}")
    env, term_fn, reward_fn = mbrl_symbolic.envs.make_env(cfg)
    buffer = random_buffer(cfg, env, n, args.seed)
    np.random.seed(cfg.seed)
    torch.manual_seed(cfg.seed)
    dynamics_model = mbrl.util.common.create_one_dim_tr_model(cfg, env.observation_space.shape, env.action_space.shape)
    trainer = mbrl.models.ModelTrainer(dynamics_model, optim_lr=cfg.overrides.model_lr,
                                       weight_decay=cfg.overrides.model_wd)
    work_dir.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    mbrl.util.common.train_model_and_save_model_and_data(dynamics_model, trainer, cfg.overrides, buffer,
                                                         work_dir=work_dir)
    return cfg, env, term_fn, reward_fn, dynamics_model, time.perf_counter() - start


def part_train_plan_throughput():
    for model in models:
        for n in sizes:
            cfg, env, term_fn, reward_fn, dynamics_model, wall = trained(model, n, out_dir / f"round_{model}_{n}")
            test = random_buffer(cfg, env, args.n_test, args.seed + 1000).get_all()
            entry: Dict[str, Any] = {"wall_s": wall, "nmse": nmse(dynamics_model, test)}
            if model == "symbolic":
                entry["equations_best_elite"] = [f"{e.lhs} = {e.rhs}" for e in dynamics_model.model.equations(digits=4)]
            print(f"[train] {model} n={n}: {wall:.2f} s, NMSE elites max {entry['nmse']['elites_max']}", flush=True)
            if "train" in parts:
                merge("train", model, {str(n): entry})
            if n != min(sizes):
                continue
            model_env = mbrl.models.ModelEnv(env, dynamics_model, term_fn, reward_fn,
                                             generator=torch.Generator().manual_seed(cfg.seed))
            if "plan" in parts:
                agent = mbrl.planning.create_trajectory_optim_agent_for_model(
                    model_env, cfg.algorithm.agent, num_particles=cfg.algorithm.num_particles)
                obs, _ = env.reset(seed=args.seed)
                agent.reset()
                agent.act(obs)  # warm-up: first-call allocations
                times = []
                for _ in range(args.plan_steps):
                    start = time.perf_counter()
                    action = agent.act(obs)
                    times.append(time.perf_counter() - start)
                    obs, _, terminated, truncated, _ = env.step(action)
                    if terminated or truncated:
                        obs, _ = env.reset()
                merge("plan", model, {"step_s_median": float(np.median(times)), "step_s_mean": float(np.mean(times)),
                                      "steps": len(times), "trained_on": n})
                print(f"[plan] {model}: {np.median(times) * 1e3:.1f} ms per step (median)", flush=True)
            if "throughput" in parts:
                rows = {}
                for batch in [int(b) for b in args.batch_sizes.split(",")]:
                    obs = np.tile(test.obs[:1], (batch, 1))
                    actions = torch.rand(batch, *env.action_space.shape) * 2 - 1
                    state = model_env.reset(obs, return_as_np=False)
                    model_env.step(actions, state, sample=True)
                    start = time.perf_counter()
                    for _ in range(args.repeats):
                        model_env.step(actions, state, sample=True)
                    rows[str(batch)] = batch * args.repeats / (time.perf_counter() - start)
                    print(f"[throughput] {model} B={batch}: {rows[str(batch)]:.3g} rows/s", flush=True)
                merge("throughput", model, rows)


def part_pets():
    for model in models:
        root = out_dir / f"pets_{model}"
        cmd = [sys.executable, "-m", "mbrl_symbolic", f"root_dir={root}", *COMMON, f"dynamics_model={model}",
               *PER_MODEL.get(model, []), f"overrides.num_steps={args.pets_steps}"]
        start = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - start
        if proc.returncode != 0:
            raise RuntimeError(f"PETS run failed ({' '.join(cmd)}):\n{proc.stderr[-3000:]}")
        results = sorted(root.rglob("results.csv"))[-1]
        with open(results) as f:
            rewards = [float(r["episode_reward"]) for r in csv.DictReader(f)]
        merge("pets", model, {"wall_s": wall, "steps": args.pets_steps, "episode_rewards": rewards,
                              "command": " ".join(cmd[1:])})
        print(f"[pets] {model}: {wall:.1f} s, episode rewards {rewards}", flush=True)


def table() -> str:
    data = json.loads(result_path.read_text())
    s = data["settings"]
    lines = [f"machine: {s['machine']}; python {s['python']}, torch {s['torch']}; "
             f"torch threads {s['torch_num_threads']}, Operon n_threads {s['operon_n_threads']}", "",
             "| measure | symbolic | mlp | symbolic / mlp |", "| --- | --- | --- | --- |"]

    def row(name, sym, mlp, fmt):
        ratio = f"{sym / mlp:.3g}" if sym is not None and mlp else "-"
        lines.append(f"| {name} | {fmt(sym) if sym is not None else '-'} | {fmt(mlp) if mlp is not None else '-'} | {ratio} |")

    def get(section, model, *keys):
        value = data.get(section, {}).get(model)
        for k in keys:
            value = value.get(k) if isinstance(value, dict) else None
        return value

    for n in sorted({int(k) for m in models for k in data.get("train", {}).get(m, {})}):
        row(f"training round, n={n} (s)", get("train", "symbolic", str(n), "wall_s"),
            get("train", "mlp", str(n), "wall_s"), lambda v: f"{v:.2f}")
        nm = {m: get("train", m, str(n), "nmse", "elites_max") for m in models}
        lines.append(f"| NMSE per dim (worst elite), n={n} | "
                     + " | ".join(", ".join(f"{v:.1e}" for v in nm[m]) if nm.get(m) else "-" for m in ("symbolic", "mlp"))
                     + " | |")
    row("planning step (s, median)", get("plan", "symbolic", "step_s_median"), get("plan", "mlp", "step_s_median"),
        lambda v: f"{v:.4f}")
    for b in sorted({int(k) for m in models for k in data.get("throughput", {}).get(m, {})}):
        row(f"ModelEnv.step rows/s, B={b}", get("throughput", "symbolic", str(b)), get("throughput", "mlp", str(b)),
            lambda v: f"{v:.3g}")
    row(f"stock PETS, {get('pets', 'symbolic', 'steps') or get('pets', 'mlp', 'steps') or args.pets_steps} steps, "
        "total wall (s)",
        get("pets", "symbolic", "wall_s"), get("pets", "mlp", "wall_s"), lambda v: f"{v:.1f}")
    for m in models:
        if get("pets", m, "episode_rewards"):
            lines.append(f"\nPETS {m} episode rewards: {get('pets', m, 'episode_rewards')}")
    return "\n".join(lines)


print(f"mbrl_symbolic {mbrl_symbolic.__file__}; torch threads {torch.get_num_threads()}; "
      f"Operon n_threads {args.operon_threads}; parts {parts}; sizes {sizes}", flush=True)
if {"train", "plan", "throughput"} & set(parts):
    part_train_plan_throughput()
if "pets" in parts:
    part_pets()
print(table())
print(f"wrote {result_path}")
