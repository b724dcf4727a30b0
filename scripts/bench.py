"""Symbolic vs MLP world models on CartPole, side by side on this machine.

Every model's config is this run's config (scripts/conf/bench.yaml: the plugin's config with
`overrides=pets_cartpole`, and any key given on the command line) with the model's own
`dynamics_model` (symbolic, mlp; `zero` is the symbolic config's env with a model that predicts no
change at no cost: its planning time is CEM's own). The models are trained, scored and planned with
MBRL-lib's components exactly as `mbrl.algorithms.pets.train` does (through scripts/_common.py).
Parts (`measure.parts`):

- `train`: one training round on n random-policy transitions, for each n of `measure.sizes`: wall
  time and per-dimension NMSE on `measure.n_test` held-out random-policy transitions;
- `plan`: wall time of one `TrajectoryOptimizerAgent.act` (CEM) per environment step, with the
  model of the smallest n, the models taking turns step by step;
- `throughput`: rows per second of `ModelEnv.step` (the planner's call) at planning batch sizes;
- `pets`: stock PETS (`mbrl-symbolic` console script on this config, fresh process) for
  `measure.pets_steps` steps: total wall time and episode rewards.

Each part merges its results into `<measure.out>/bench.json`, so parts can run in separate calls
(`measure.parts=[train] measure.sizes=[5000]`); the table printed at the end is built from that
file (`measure.parts=[table]` prints only the table). `measure.tiny=true` runs a seconds-long smoke
configuration (CI).

    .venv/bin/python scripts/bench.py measure.out=/tmp/bench                 # train, plan, throughput
    .venv/bin/python scripts/bench.py measure.out=/tmp/bench measure.parts=[pets]

Settings: scripts/conf/bench.yaml (`measure.*`, and any mbrl-symbolic key for every model: e.g.
`overrides=pets_inv_pendulum`, `seed=1`, `torch_num_threads=2`).
"""
import csv
import json
import os
import pathlib
import platform
import subprocess
import sys
import time
from typing import Any, Dict, List, Tuple

import hydra
import numpy as np
import omegaconf
import torch
from hydra.core.hydra_config import HydraConfig

import mbrl_symbolic
import _common
import _sweep
from mbrl_symbolic.algebra import size

PARTS = ("train", "plan", "throughput", "pets", "table")
# measure.tiny=true: the measures at a size that runs in seconds, every part included.
TINY_MEASURE = {"sizes": [40], "n_test": 200, "plan_steps": 2, "batch_sizes": [63], "repeats": 2, "pets_steps": 6,
                "mlp_epochs": 3, "operon_threads": 1}
TINY_COMMON = ["overrides.cem_population_size=20", "overrides.planning_horizon=3", "overrides.cem_num_iters=1",
               "algorithm.num_particles=3", "overrides.trial_length=6", "overrides.num_elites=3",
               "dynamics_model.ensemble_size=3"]
TINY_MODEL = {"symbolic": ["dynamics_model.regressor.population_size=40", "++dynamics_model.regressor.generations=10",
                           "++dynamics_model.regressor.max_evaluations=2000"],
              "mlp": ["dynamics_model.hid_size=16"], "zero": []}
# Keys that each model's config sets itself, whatever this run's command line says.
OWN_KEYS = ("dynamics_model", "root_dir", "overrides.num_steps")


def settings(cfg: omegaconf.DictConfig) -> omegaconf.DictConfig:
    """``cfg.measure``, with tiny mode's sizes where ``measure.tiny`` is set."""
    m = cfg.measure.copy()
    if m.tiny:
        m = omegaconf.OmegaConf.merge(m, TINY_MEASURE)
        m.parts = list(dict.fromkeys([*m.parts, "pets"]))
    unknown = set(m.parts) - set(PARTS) or set(m.models) - {"symbolic", "mlp", "zero"}
    if unknown:
        raise SystemExit(f"measure.parts takes {list(PARTS)} and measure.models symbolic, mlp, zero: not {sorted(unknown)}")
    return m


def overrides(m: omegaconf.DictConfig, model: str) -> List[str]:
    """``model``'s overrides of scripts/conf/bench.yaml: this run's command line (the paper's CartPole
    settings as pets_cartpole ships them, 7 members, CEM population 350, horizon 15, 5 iterations,
    20 particles, unless it says otherwise), the model, its Operon threads and tiny mode's settings.
    pets_cartpole's 5 elites stay: the paper's 3 cannot run with MBRL-lib's GaussianMLP, whose
    random_model propagation needs the batch (350 x 20) to be a multiple of the number of elites."""
    own = [o for o in HydraConfig.get().overrides.task
           if not o.split("=", 1)[0].lstrip("+~").startswith(("measure.", *OWN_KEYS))]
    per_model = [f"dynamics_model={'symbolic' if model == 'zero' else model}"]
    if model == "symbolic" and m.operon_threads is not None:
        per_model.append(f"dynamics_model.regressor.n_threads={m.operon_threads}")
    if m.tiny:
        per_model += [*TINY_COMMON, *TINY_MODEL[model]]
    return [*own, *per_model]


def nmse(model, batch) -> Dict[str, List[float]]:
    """Per-dimension NMSE of every member on held-out transitions (squared error / target variance)."""
    with torch.no_grad():
        score, _ = model.eval_score(batch)  # (E, B, out), MBRL-lib's own scoring
    target = _common.model_targets(model, batch)  # (B, out)
    per_member = score.double().mean(dim=1).cpu().numpy() / target.var(axis=0)  # (E, out)
    elites = list(getattr(model.model, "elite_models", None) or range(len(per_member)))
    return {"elites_max": per_member[elites].max(axis=0).tolist(), "all_max": per_member.max(axis=0).tolist(),
            "elites_median": np.median(per_member[elites], axis=0).tolist()}


def merge(m: omegaconf.DictConfig, section: str, key: str, value: Any) -> None:
    """Merges ``value`` into ``bench.json``'s ``section`` and ``key``, with this run's settings and command."""
    path = pathlib.Path(m.out) / "bench.json"
    data = json.loads(path.read_text()) if path.exists() else {}
    data.setdefault(section, {}).setdefault(key, {}).update(value)
    data["settings"] = {
        "machine": f"{platform.node()} {platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "python": platform.python_version(), "torch": torch.__version__, "torch_num_threads": torch.get_num_threads(),
        "operon_n_threads": m.operon_threads, "overrides": {model: overrides(m, model) for model in m.models},
        "mlp_epochs_train_round": m.mlp_epochs, "n_test": m.n_test, "tiny": m.tiny,
    }
    command = " ".join(sys.argv)
    data["commands"] = data.get("commands", []) + ([command] if command not in data.get("commands", []) else [])
    path.write_text(json.dumps(data, indent=2))


def time_planning(m: omegaconf.DictConfig, seed: int, planners: Dict[str, Tuple[Any, Any]]
                  ) -> Dict[str, Dict[str, Any]]:
    """Median wall time of one ``agent.act`` per model, ``planners[name] = (env, agent)``. The
    models take turns, one timed step each, so the VM's drift in speed (the floor moved from 63 to
    112 ms per step within minutes here) falls on all of them alike and their ratio holds."""
    obs = {}
    for name, (env, agent) in planners.items():
        obs[name], _ = env.reset(seed=seed)
        agent.reset()
        agent.act(obs[name])  # warm-up: first-call allocations and traces
    times: Dict[str, List[float]] = {name: [] for name in planners}
    for _ in range(m.plan_steps):
        for name, (env, agent) in planners.items():
            start = time.perf_counter()
            action = agent.act(obs[name])
            times[name].append(time.perf_counter() - start)
            obs[name], _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                obs[name], _ = env.reset()
    return {name: {"step_s_median": float(np.median(t)), "step_s_mean": float(np.mean(t)), "steps": len(t)}
            for name, t in times.items()}


def time_model_env(m: omegaconf.DictConfig, env, model_env, obs) -> Dict[str, float]:
    """Rows per second of ``ModelEnv.step`` at each batch size of ``measure.batch_sizes``."""
    rows = {}
    for batch in m.batch_sizes:
        actions = torch.rand(batch, *env.action_space.shape) * 2 - 1
        state = model_env.reset(np.tile(obs, (batch, 1)), return_as_np=False)
        model_env.step(actions, state, sample=True)
        start = time.perf_counter()
        for _ in range(m.repeats):
            model_env.step(actions, state, sample=True)
        rows[str(batch)] = batch * m.repeats / (time.perf_counter() - start)
    return rows


def part_train_plan_throughput(m: omegaconf.DictConfig, seed: int) -> None:
    planners: Dict[str, Tuple[Any, Any]] = {}
    fits: Dict[str, Tuple[Any, int, float]] = {}
    for model_name in m.models:
        cfg = hydra.compose("bench", [*overrides(m, model_name), f"overrides.num_epochs_train_model={m.mlp_epochs}"])
        _, _, _, test = _common.random_data(cfg, m.n_test, seed + 1000)
        test = test.get_all()
        for n in m.sizes:
            env, term_fn, reward_fn, buffer = _common.random_data(cfg, n, seed)
            np.random.seed(cfg.seed)
            torch.manual_seed(cfg.seed)
            model = _common.zero_cost_model(cfg, env) if model_name == "zero" else _common.build_model(cfg, env)
            work_dir = pathlib.Path(m.out) / f"round_{model_name}_{n}"
            work_dir.mkdir(parents=True, exist_ok=True)
            wall = _common.train_round(cfg, model, _common.build_trainer(cfg, model), buffer, work_dir)
            entry: Dict[str, Any] = {"wall_s": wall, "nmse": nmse(model, test)}
            if model_name == "symbolic":
                entry["equations_best_elite"] = [f"{e.lhs} = {e.rhs}" for e in model.model.equations(digits=4)]
                entry["fit_seconds"] = model.model.last_round.fit_seconds
                entry["nodes_best_elite"] = [size(e) for e in model.model.expressions()[model.model.elite_models[0]]]
            print(f"[train] {model_name} n={n}: {wall:.2f} s, NMSE elites max {entry['nmse']['elites_max']}", flush=True)
            if "train" in m.parts and model_name != "zero":
                merge(m, "train", model_name, {str(n): entry})
            if n != min(m.sizes):
                continue
            model_env, agent = _common.build_agent(cfg, env, model, term_fn, reward_fn)
            if "plan" in m.parts:
                planners[model_name] = (env, agent)
                fits[model_name] = (model, n, wall)
            if "throughput" in m.parts:
                rows = time_model_env(m, env, model_env, test.obs[0])
                merge(m, "throughput", model_name, rows)
                print(f"[throughput] {model_name}: " + ", ".join(f"B={b}: {v:.3g} rows/s" for b, v in rows.items()))
    if planners:
        for model_name, plan in time_planning(m, seed, planners).items():
            model, n, wall = fits[model_name]
            plan["trained_on"] = n
            build = getattr(getattr(model.model, "evaluator", None), "build_seconds", None)
            if build is not None:  # the compiled planner path's build, against this round's fit
                plan.update(build_s=build, build_over_fit=build / wall)
            merge(m, "plan", model_name, plan)
            print(f"[plan] {model_name}: {plan['step_s_median'] * 1e3:.1f} ms per step (median)", flush=True)


def part_pets(m: omegaconf.DictConfig) -> None:
    for model_name in [model for model in m.models if model != "zero"]:
        root = pathlib.Path(m.out) / f"pets_{model_name}"
        # The console script on this run's config file, so that the PETS run and the parts above
        # share every setting.
        cmd = [sys.executable, "-m", "mbrl_symbolic", "--config-dir", _sweep.CONF, "--config-name", "bench",
               f"root_dir={root}", *overrides(m, model_name), f"overrides.num_steps={m.pets_steps}"]
        start = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - start
        if proc.returncode != 0:
            raise RuntimeError(f"PETS run failed ({' '.join(cmd)}):\n{proc.stderr[-3000:]}")
        with open(sorted(root.rglob("results.csv"))[-1]) as f:
            rewards = [float(r["episode_reward"]) for r in csv.DictReader(f)]
        merge(m, "pets", model_name, {"wall_s": wall, "steps": m.pets_steps, "episode_rewards": rewards,
                                         "command": " ".join(cmd[1:])})
        print(f"[pets] {model_name}: {wall:.1f} s, episode rewards {rewards}", flush=True)


def table(m: omegaconf.DictConfig) -> str:
    """The comparison table, from ``bench.json``."""
    data = json.loads((pathlib.Path(m.out) / "bench.json").read_text())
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
    steps = get("pets", "symbolic", "steps") or get("pets", "mlp", "steps") or m.pets_steps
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


def main(cfg: omegaconf.DictConfig) -> None:
    m = settings(cfg)
    m.out = str(_sweep.out_dir(cfg))
    pathlib.Path(m.out).mkdir(parents=True, exist_ok=True)
    print(f"mbrl_symbolic {mbrl_symbolic.__file__}; torch threads {torch.get_num_threads()}; "
          f"Operon n_threads {m.operon_threads}; parts {list(m.parts)}; sizes {list(m.sizes)}", flush=True)
    if {"train", "plan", "throughput"} & set(m.parts):
        part_train_plan_throughput(m, int(cfg.seed))
    if "pets" in m.parts:
        part_pets(m)
    print(table(m))
    print(f"wrote {pathlib.Path(m.out) / 'bench.json'}")


if __name__ == "__main__":
    _sweep.app("bench", main)
