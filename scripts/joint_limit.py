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
the change's variance in that band. Writes `<out>/joint_limit_ends.csv`, `<out>/joint_limit.csv`
and a summary.

    .venv/bin/mbrl-symbolic root_dir=$PWD/exp/invpend seed=1 overrides=pets_inv_pendulum \\
        algorithm.initial_exploration_steps=200 overrides.num_steps=1000
    .venv/bin/python scripts/joint_limit.py --run-dir exp/invpend/pets/default/gym___InvertedPendulum-v4/<date>/<time>
"""
import argparse
import csv
import pathlib

import numpy as np
import omegaconf
import torch

import _common
from mbrl_symbolic.envs import make_env
from mbrl_symbolic.fitting.round import shell_split

# The run's saved model (None), and fits with the shipped operator set as it is and with the
# hinge operators added to it.
SYMBOLS = {"saved": None, "default": "", "default+fmin,fmax": ",fmin,fmax"}
BANDS = [(-0.1, 0.1), (0.8, 0.9), (0.9, 0.97), (0.97, 1.0), (0.99, 1.01)]
OBS = ["x", "theta", "x_dot", "theta_dot"]
FIELDS = ["symbols", "x_low", "x_high", "output", "nmse", "train_s"]
RAIL = 0.95  # |x| from which the cart is at the slider's end (its range is |x| <= 1)


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run-dir", type=pathlib.Path, required=True, help="a pets_inv_pendulum run folder")
    parser.add_argument("--symbols", nargs="*", default=list(SYMBOLS), choices=list(SYMBOLS),
                        help="saved: the run's own model; the others: operator sets to refit with (none: only list the episode ends)")
    parser.add_argument("--n-test", type=int, default=200, help="test transitions per band")
    parser.add_argument("--overrides", nargs="*", default=[], help="extra Hydra overrides for every fit")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("exp/joint_limit"))
    return parser.parse_args()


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


def main() -> None:
    args = parse_args()
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    stored = np.load(args.run_dir / "replay_buffer.npz")

    ends = np.flatnonzero(stored["terminated"])
    with open(args.out / "joint_limit_ends.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["row", "x", "theta"])
        for i in ends:
            writer.writerow([int(i), float(stored["next_obs"][i, 0]), float(stored["next_obs"][i, 1])])
    print(f"{len(ends)} terminal transitions; cart position there: {np.round(stored['next_obs'][ends, 0], 3)}")
    run_cfg = omegaconf.OmegaConf.load(args.run_dir / ".hydra" / "config.yaml")
    n_random = int(run_cfg.algorithm.initial_exploration_steps)
    cfg = _common.compose(["overrides=pets_inv_pendulum", f"seed={run_cfg.seed}", "device=cpu"])
    random_x = _common.random_data(cfg, n_random, int(run_cfg.seed))[3].get_all().obs[:, 0]
    print(f"the run's {n_random} random transitions: cart position in [{random_x.min():.2f}, {random_x.max():.2f}]")
    # The rows at the rail lie at the data's edge, where the held-out shell is: no search sees
    # those. While the buffer has not wrapped (its first rows are still the random ones), its
    # first rows are each round's data; else only the whole buffer is counted.
    x = np.concatenate([stored["obs"], stored["action"]], axis=1)
    in_order = len(random_x) == n_random and np.allclose(x[:n_random, 0], random_x)
    for n in range(n_random, len(x) + 1, int(run_cfg.overrides.freq_train_model)) if in_order else [len(x)]:
        _, (shell_x, _) = shell_split([(x[:n], (stored["next_obs"] - stored["obs"])[:n])],
                                      float(run_cfg.dynamics_model.selection.shell_fraction), inputs=len(OBS))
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
    rows, table = [], []
    for label in args.symbols:
        if SYMBOLS[label] is None:
            env = make_env(run_cfg)[0]
            model, train_s = _common.build_model(run_cfg, env), float("nan")
            model.load(args.run_dir)
        else:
            cfg = _common.compose(["overrides=pets_inv_pendulum", "seed=0", "device=cpu", *args.overrides])
            cfg.dynamics_model.regressor.allowed_symbols += SYMBOLS[label]
            env, _, _, buffer = _common.random_data(cfg, 0, 0, capacity=len(stored["obs"]))
            buffer.load(args.run_dir)
            model = _common.build_model(cfg, env)
            train_s = _common.train_round(cfg, model, _common.build_trainer(cfg, model), buffer)
        rng = np.random.default_rng(0)
        for band in BANDS:
            inputs, changes = mujoco_transitions(env, box_low, box_high, band, args.n_test, rng)
            with torch.no_grad():
                predicted = model.model.forward(torch.as_tensor(inputs, dtype=torch.float32),
                                                use_propagation=False)[0].numpy()[..., :len(OBS)]
            nmse = np.median(((predicted - changes) ** 2).mean(axis=1), axis=0) / changes.var(axis=0)
            for name, value in zip(OBS, nmse):
                rows.append({"symbols": label, "x_low": band[0], "x_high": band[1], "output": name,
                             "nmse": float(value), "train_s": round(train_s, 1)})
            table.append([f"`{label}`", f"[{band[0]}, {band[1]}]", *(f"{v:.1e}" for v in nmse), round(train_s, 1)])
            print(f"{label:20s} x in [{band[0]:+.2f}, {band[1]:+.2f}]: NMSE "
                  + ", ".join(f"{n} {v:.1e}" for n, v in zip(OBS, nmse)) + f" (round {train_s:.0f} s)")

    with open(args.out / "joint_limit.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    header = ["symbols", "cart position", *(f"{n} NMSE" for n in OBS), "round s"]
    (args.out / "joint_limit_summary.md").write_text(_common.markdown_table(header, table))
    print(f"wrote {args.out}/joint_limit.csv and joint_limit_summary.md")


if __name__ == "__main__":
    main()
