"""Where the MuJoCo InvertedPendulum episodes end, and how well symbolic laws predict the cart's
joint limit (the slider's range |x| <= 1) with and without the hinge operators `fmin` / `fmax`.

Input: the run folder of a stock PETS run on `pets_inv_pendulum` (its `replay_buffer.npz`, saved
by `pets.train` at every training round). Part 1 lists the terminal transitions in that buffer
(cart position and pole angle), how many of the buffer's rows at the rail the held-out shell
(`selection.holdout=shell`) takes, how far the rail's rows pull a linear law of each velocity
fitted by least squares, and the cart positions of the run's random transitions, collected
again as `pets.train` collected them (its seed and `initial_exploration_steps`). Part 2 takes the
run's own model as its last round left it (`saved`) and refits the symbolic model on the whole
buffer once per operator set, then scores each model's one-step prediction against MuJoCo itself: states drawn
uniformly in the buffer's 5-95 % box with the cart put in a band of positions (moving towards the
rail outside the middle band), a uniform random force, the true next state from `env.step`. The
score is the mean squared error of each observation's change, median over the members, divided by
the change's variance in that band. One job per run folder (`measure.run_dir`); the rows of every job
go to `<measure.out>/joint_limit_ends.csv`, `joint_limit.csv` and `joint_limit_summary.md`.

    .venv/bin/mbrl-symbolic root_dir=$PWD/exp/invpend seed=1 overrides=pets_inv_pendulum \\
        algorithm.initial_exploration_steps=200 overrides.num_steps=1000
    .venv/bin/python scripts/joint_limit.py \\
        measure.run_dir=exp/invpend/pets/default/gym___InvertedPendulum-v4/<date>/<time>

Settings: scripts/conf/joint_limit.yaml (`measure.*`, and any mbrl-symbolic key: the refits' config,
`overrides=pets_inv_pendulum`); the saved model and its settings are the run's own, from
`<measure.run_dir>/.hydra/config.yaml`.
"""
import csv
import pathlib
from typing import Dict, List

import hydra
import numpy as np
import omegaconf
import torch

import _common
import _sweep
from mbrl_symbolic.envs import make_env
from mbrl_symbolic.fitting import shell_split

# The run's saved model (None), and fits with the shipped operator set as it is and with the
# hinge operators added to it.
SYMBOLS = {"saved": None, "default": "", "default+fmin,fmax": ",fmin,fmax"}
BANDS = [(-0.1, 0.1), (0.8, 0.9), (0.9, 0.97), (0.97, 1.0), (0.99, 1.01)]
OBS = ["x", "theta", "x_dot", "theta_dot"]
FIELDS = ["run", "seed", "symbols", "x_low", "x_high", "output", "nmse", "train_s"]
RAIL = 0.95  # |x| from which the cart is at the slider's end (its range is |x| <= 1)

def mujoco_transitions(env, box_low: np.ndarray, box_high: np.ndarray, band, n: int, rng) -> tuple:
    """``n`` (state, force) inputs with the cart in ``band`` and MuJoCo's observation changes."""
    inputs, changes = [], []
    for k in range(n):
        env.reset(seed=k)
        state = rng.uniform(box_low, box_high)
        state[0] = rng.uniform(*band)
        if band[0] > 0:  # towards the rail
            state[2] = abs(state[2]) + 0.2
        env.unwrapped.set_state(state[:2], state[2:])
        force = rng.uniform(-3.0, 3.0, size=1)
        next_obs, *_ = env.step(force.astype(np.float32))
        inputs.append(np.concatenate([state, force]))
        changes.append(next_obs - state)
    return np.array(inputs), np.array(changes)


def measure(cfg: omegaconf.DictConfig) -> List[dict]:
    """The run's episode ends (``end`` rows), and each model's NMSE per band and observation
    (``nmse`` rows)."""
    m = cfg.measure
    unknown = set(m.symbols) - set(SYMBOLS)
    if unknown:
        raise SystemExit(f"measure.symbols: unknown {sorted(unknown)}; known: {list(SYMBOLS)}")
    run_dir = pathlib.Path(hydra.utils.to_absolute_path(m.run_dir))
    stored = np.load(run_dir / "replay_buffer.npz")
    run_cfg = omegaconf.OmegaConf.load(run_dir / ".hydra" / "config.yaml")
    env = make_env(run_cfg)[0]
    saved = _common.build_model(run_cfg, env)
    saved.load(run_dir)

    ends = np.flatnonzero(stored["terminated"])
    rows = [{"part": "end", "run": str(run_dir), "row": int(i), "x": float(stored["next_obs"][i, 0]),
             "theta": float(stored["next_obs"][i, 1])} for i in ends]
    print(f"{len(ends)} terminal transitions; cart position there: {np.round(stored['next_obs'][ends, 0], 3)}")
    n_random = int(run_cfg.algorithm.initial_exploration_steps)
    random_x = _common.random_data(run_cfg, n_random, int(run_cfg.seed))[3].get_all().obs[:, 0]
    print(f"the run's {n_random} random transitions: cart position in [{random_x.min():.2f}, {random_x.max():.2f}]")
    # The rows at the rail lie at the data's edge, where the held-out shell is: no search sees
    # those. While the buffer has not wrapped (its first rows are still the random ones), its
    # first rows are each round's data; else only the whole buffer is counted.
    x = np.concatenate([stored["obs"], stored["action"]], axis=1)
    in_order = len(random_x) == n_random and np.allclose(x[:n_random, 0], random_x)
    for n in range(n_random, len(x) + 1, int(run_cfg.overrides.freq_train_model)) if in_order else [len(x)]:
        _, (shell_x, _) = shell_split([(x[:n], (stored["next_obs"] - stored["obs"])[:n])],
                                      saved.model.settings.shell_fraction, inputs=len(OBS))
        print(f"{'the round on' if in_order else 'the whole buffer,'} {n} transitions: "
              f"{int((np.abs(x[:n, 0]) >= RAIL).sum())} with the cart at the rail (|x| >= {RAIL}), "
              f"{int((np.abs(shell_x[:, 0]) >= RAIL).sum())} of them in the held-out shell ({len(shell_x)} rows)")

    # What the rail's rows do to a law without a rail when its constants are fitted by least
    # squares on every row: each velocity's linear law, fitted with and without them, scored on the rest.
    free = np.abs(stored["next_obs"][:, 0]) < RAIL
    design = np.concatenate([x, np.ones((len(x), 1))], axis=1)
    for j in (2, 3):
        target = stored["next_obs"][:, j]
        nmse = [np.mean((design[free] @ np.linalg.lstsq(design[rows], target[rows], rcond=None)[0] - target[free]) ** 2)
                / target[free].var() for rows in (free, np.ones(len(x), bool))]
        print(f"{OBS[j]}' by a linear law, NMSE on the {int(free.sum())} rows away from the rail: "
              f"{nmse[0]:.1e} fitted on them, {nmse[1]:.1e} fitted on all {len(x)} rows")

    box_low, box_high = np.percentile(stored["obs"], 5, axis=0), np.percentile(stored["obs"], 95, axis=0)
    for label in m.symbols:
        if SYMBOLS[label] is None:
            model, train_s = saved, float("nan")
        else:
            symbols = cfg.dynamics_model.regressor.allowed_symbols + SYMBOLS[label]
            refit_cfg = _common.with_overrides(cfg, {"dynamics_model.regressor.allowed_symbols": symbols})
            env, _, _, buffer = _common.random_data(refit_cfg, 0, int(cfg.seed), capacity=len(stored["obs"]))
            buffer.load(run_dir)
            model = _common.build_model(refit_cfg, env)
            train_s = _common.train_round(refit_cfg, model, _common.build_trainer(refit_cfg, model), buffer)
        rng = np.random.default_rng(0)
        for band in BANDS:
            inputs, changes = mujoco_transitions(env, box_low, box_high, band, m.n_test, rng)
            with torch.no_grad():
                predicted = model.model.forward(torch.as_tensor(inputs, dtype=torch.float32),
                                                use_propagation=False)[0].numpy()[..., :len(OBS)]
            nmse = np.median(((predicted - changes) ** 2).mean(axis=1), axis=0) / changes.var(axis=0)
            for name, value in zip(OBS, nmse):
                rows.append({"part": "nmse", "run": str(run_dir), "seed": int(run_cfg.seed), "symbols": label,
                             "x_low": band[0], "x_high": band[1], "output": name, "nmse": float(value),
                             "train_s": round(train_s, 1)})
            print(f"{label:20s} x in [{band[0]:+.2f}, {band[1]:+.2f}]: NMSE "
                  + ", ".join(f"{n} {v:.1e}" for n, v in zip(OBS, nmse)) + f" (round {train_s:.0f} s)")
    return rows


def summarise(rows: List[Dict], out: pathlib.Path) -> None:
    """``joint_limit_ends.csv`` (the ``end`` rows), ``joint_limit.csv`` (the ``nmse`` rows) and
    ``joint_limit_summary.md``: per run (named by its seed), model and band, each observation's NMSE."""
    for name, part, fields in (("joint_limit_ends.csv", "end", ["run", "row", "x", "theta"]),
                               ("joint_limit.csv", "nmse", FIELDS)):
        with open(out / name, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
            writer.writeheader()
            writer.writerows(_sweep.cells(rows, part=part))
    table = []
    scored = _sweep.cells(rows, part="nmse")
    for run, label, band in dict.fromkeys((r["run"], r["symbols"], (r["x_low"], r["x_high"])) for r in scored):
        cell = _sweep.cells(scored, run=run, symbols=label, x_low=band[0], x_high=band[1])
        nmse = {r["output"]: r["nmse"] for r in cell}
        table.append([cell[0]["seed"], f"`{label}`", f"[{band[0]}, {band[1]}]", *(f"{nmse[n]:.1e}" for n in OBS), cell[0]["train_s"]])
    header = ["run's seed", "symbols", "cart position", *(f"{n} NMSE" for n in OBS), "round s"]
    (out / "joint_limit_summary.md").write_text(_common.markdown_table(header, table))
    print(f"wrote {out}/joint_limit.csv and joint_limit_summary.md")


if __name__ == "__main__":
    _sweep.main("joint_limit", measure)
