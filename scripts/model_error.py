"""Model error against training-set size on CartPole random-policy data (the paper's Fig. 5).

For each model (symbolic, mlp, sindy), training size and seed: collect that many random-policy
transitions of `cartpole_continuous`, build the model with `create_one_dim_tr_model` from the plugin's
config composed with `overrides=pets_cartpole dynamics_model=<model>`, train it with one
`train_model_and_save_model_and_data` round (MBRL-lib's ModelTrainer, as PETS does), and score it on
a fixed evaluation set of random-policy transitions. The score is the MSE of the next-state
prediction (= of the state delta), averaged over output dimensions (the paper's L) and per
dimension, averaged over the elite members. Rows are appended to `<out>/model_error.csv` and done
(model, size, seed) triples are skipped, so the run can be split into short pieces.

    .venv/bin/python scripts/model_error.py --models symbolic mlp sindy --sizes 10 20 50 --seeds 0 1 2
    .venv/bin/python scripts/model_error.py --plot-only
"""
import argparse
import pathlib
import time

import numpy as np
import torch

import _common

parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
parser.add_argument("--models", nargs="+", default=["symbolic", "mlp", "sindy"])
parser.add_argument("--sizes", type=int, nargs="+", default=[10, 20, 50, 100, 200, 500, 1000, 2000, 5000])
parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
parser.add_argument("--eval-size", type=int, default=50_000, help="fixed evaluation set (random policy)")
parser.add_argument("--eval-seed", type=int, default=12345)
parser.add_argument("--overrides", nargs="*", default=[
    # The paper's MLP training (up to 2000 epochs, patience 25, held-out elite selection); the
    # symbolic model fits once per round whatever the epochs say.
    "overrides.num_epochs_train_model=2000", "overrides.patience=25", "overrides.validation_ratio=0.1",
    # Operon's evaluation budget pinned to 2e5 (the plugin's default when docs/results.md was
    # measured; it is 1e5 since), so resumed pieces all search alike.
    "++overrides.symbolic_max_evaluations=200000",
], help="extra Hydra overrides for every model")
parser.add_argument("--label", default=None,
                    help="name written in the model column instead of the model's (e.g. for a budget variant)")
parser.add_argument("--torch-threads", type=int, default=1)
parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("exp/model_error"))
parser.add_argument("--plot-only", action="store_true")
args = parser.parse_args()

OBS_NAMES = ["x", "x_dot", "theta", "theta_dot"]  # mbrl's CartPoleEnv state order
FIELDS = ["model", "size", "seed", "mse", *[f"mse_{n}" for n in OBS_NAMES], "train_s", "elites"]
csv_path = args.out / "model_error.csv"


def plot(csv_file: pathlib.Path, png: pathlib.Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = _common.read_rows(csv_file)
    fig, ax = plt.subplots(figsize=(5, 3.6), dpi=90)
    for model in sorted({r["model"] for r in rows}):
        sizes = sorted({int(r["size"]) for r in rows if r["model"] == model})
        vals = [[float(r["mse"]) for r in rows if r["model"] == model and int(r["size"]) == s] for s in sizes]
        med = [np.median(v) for v in vals]
        ax.plot(sizes, med, marker="o", label=f"{model} (median)")
        ax.fill_between(sizes, [min(v) for v in vals], [max(v) for v in vals], alpha=0.2)
    ax.set(xscale="log", yscale="log", xlabel="training transitions (random policy)",
           ylabel="model error L (MSE, mean over dims)", title="CartPole model error (band: min-max over seeds)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(png)
    # The same numbers as a markdown table: median [min, max] over seeds, per model and size.
    models = sorted({r["model"] for r in rows})
    sizes = sorted({int(r["size"]) for r in rows})
    lines = ["| transitions | " + " | ".join(models) + " |", "| --- |" + " --- |" * len(models)]
    for size in sizes:
        cells = []
        for model in models:
            v = [float(r["mse"]) for r in rows if r["model"] == model and int(r["size"]) == size]
            cells.append(f"{np.median(v):.2e} [{min(v):.1e}, {max(v):.1e}] (n={len(v)})" if v else "-")
        lines.append(f"| {size} | " + " | ".join(cells) + " |")
    (png.parent / "model_error_summary.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"wrote {png}")


if args.label and len(args.models) != 1:
    parser.error("--label names one model; pass exactly one --models entry with it")
if args.plot_only:
    plot(csv_path, args.out / "model_error.png")
    raise SystemExit(0)

_common.set_threads(args.torch_threads)
args.out.mkdir(parents=True, exist_ok=True)
done = {(r["model"], int(r["size"]), int(r["seed"])) for r in _common.read_rows(csv_path)}

base = _common.compose(["overrides=pets_cartpole", "device=cpu", *args.overrides])
env, *_ = _common.make_env(base)
eval_buffer = _common.new_buffer(base, env, args.eval_size, args.eval_seed)
# The evaluation set is collected once per output folder, so resumed pieces score on the same rows.
eval_dir = args.out / f"eval_set_{args.eval_size}_{args.eval_seed}"
if (eval_dir / "replay_buffer.npz").exists():
    eval_buffer.load(eval_dir)
else:
    _common.collect_random(env, eval_buffer, args.eval_size, args.eval_seed)
    eval_dir.mkdir(parents=True, exist_ok=True)
    eval_buffer.save(eval_dir)
eval_batch = eval_buffer.get_all()
print(f"torch threads {torch.get_num_threads()}; evaluation set: {len(eval_buffer)} random transitions")

for model_name in args.models:
    cfg = _common.compose(["overrides=pets_cartpole", f"dynamics_model={model_name}", "device=cpu", *args.overrides])
    if "regressor" in cfg.dynamics_model and "n_threads" in cfg.dynamics_model.regressor:
        print(f"{model_name}: Operon n_threads {cfg.dynamics_model.regressor.n_threads}")
    label = args.label or model_name
    for seed in args.seeds:
        for size in args.sizes:
            if (label, size, seed) in done:
                continue
            cfg.seed = seed
            np.random.seed(seed)
            torch.manual_seed(seed)
            buffer = _common.new_buffer(cfg, env, size, seed)
            _common.collect_random(env, buffer, size, seed)
            model = _common.build_model(cfg, env)
            start = time.perf_counter()
            _common.train(cfg, model, _common.build_trainer(cfg, model), buffer)
            train_s = time.perf_counter() - start
            score, _ = model.eval_score(eval_batch)  # (E, B, out): squared error per member
            elites = list(model.model.elite_models) if model.model.elite_models else list(range(len(model)))
            per_dim = score[elites].mean(dim=(0, 1)).double().cpu().numpy()
            row = {"model": label, "size": size, "seed": seed, "mse": float(per_dim.mean()),
                   **{f"mse_{n}": float(v) for n, v in zip(OBS_NAMES, per_dim)},
                   "train_s": round(train_s, 2), "elites": " ".join(map(str, elites))}
            _common.append_rows(csv_path, [row], FIELDS)
            print(row, flush=True)
plot(csv_path, args.out / "model_error.png")
