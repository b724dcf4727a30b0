"""Model error against training-set size on random-policy data (the paper's Fig. 5, on CartPole by default).

For each model (symbolic, mlp, sindy), training size and seed: collect that many random-policy
transitions of the environment of `--env` (an MBRL-lib overrides file, `pets_cartpole` by default,
and `--overrides` such as `overrides.env=gym___Pendulum-v1`), build the model from the plugin's
config composed with `overrides=<env> dynamics_model=<model>`, train it with one PETS training round
(MBRL-lib's ModelTrainer) and score it on a fixed evaluation set of random-policy transitions. The
score is the MSE of the next-state prediction (= of the state delta) per observation dimension,
averaged over the elite members, and its mean over the dimensions (the paper's L). Rows are
appended to `<out>/model_error.csv` and done (model, size, seed) triples are skipped, so a run can
be split into short pieces.

    .venv/bin/python scripts/model_error.py --models symbolic mlp sindy --sizes 10 20 50 --seeds 0 1 2
    .venv/bin/python scripts/model_error.py --plot-only
"""
import argparse
import pathlib

import numpy as np
import torch

import _common
from mbrl_symbolic.variable_names import known_names



def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--models", nargs="+", default=["symbolic", "mlp", "sindy"])
    parser.add_argument("--env", default="pets_cartpole", help="MBRL-lib overrides file of the environment")
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 20, 50, 100, 200, 500, 1000, 2000, 5000])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--eval-size", type=int, default=50_000, help="fixed evaluation set (random policy)")
    parser.add_argument("--eval-seed", type=int, default=12345)
    parser.add_argument("--overrides", nargs="*", default=[
        # The paper's MLP training (up to 2000 epochs, patience 25, held-out elite selection); the
        # symbolic model fits once per round whatever the epochs say.
        "overrides.num_epochs_train_model=2000", "overrides.patience=25", "overrides.validation_ratio=0.1",
    ], help="extra Hydra overrides for every model")
    parser.add_argument("--label", default=None,
                        help="name written in the model column instead of the model's (e.g. for a budget variant)")
    parser.add_argument("--torch-threads", type=int, default=1)
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("exp/model_error"))
    parser.add_argument("--plot-only", action="store_true")
    args = parser.parse_args()
    if args.label and len(args.models) != 1:
        parser.error("--label names one model; pass exactly one --models entry with it")
    return args


def evaluation_set(args: argparse.Namespace):
    """The fixed evaluation transitions, collected once per output folder so resumed pieces agree."""
    cfg = _common.compose([f"overrides={args.env}", "device=cpu", *args.overrides])
    folder = args.out / f"eval_set_{args.eval_size}_{args.eval_seed}"
    if (folder / "replay_buffer.npz").exists():
        _, _, _, buffer = _common.random_data(cfg, 0, args.eval_seed, capacity=args.eval_size)
        buffer.load(folder)
    else:
        _, _, _, buffer = _common.random_data(cfg, args.eval_size, args.eval_seed)
        folder.mkdir(parents=True, exist_ok=True)
        buffer.save(folder)
    return buffer.get_all()


def measure(args: argparse.Namespace, model_name: str, size: int, seed: int, eval_batch) -> dict:
    cfg = _common.compose([f"overrides={args.env}", f"dynamics_model={model_name}", "device=cpu", f"seed={seed}",
                           *args.overrides])
    np.random.seed(seed)
    torch.manual_seed(seed)
    env, _, _, buffer = _common.random_data(cfg, size, seed)
    model = _common.build_model(cfg, env)
    train_s = _common.train_round(cfg, model, _common.build_trainer(cfg, model), buffer)
    with torch.no_grad():
        score, _ = model.eval_score(eval_batch)  # (E, B, out): squared error per member
    score = score[..., : eval_batch.obs.shape[1]]  # the next state's dimensions (not a learned reward)
    elites = list(model.model.elite_models) if getattr(model.model, "elite_models", None) else list(range(len(model)))
    per_dim = score[elites].mean(dim=(0, 1)).double().cpu().numpy()
    return {"model": args.label or model_name, "size": size, "seed": seed, "mse": float(per_dim.mean()),
            **{f"mse_{n}": float(v) for n, v in zip(obs_names(cfg, env), per_dim)}, "train_s": round(train_s, 2),
            "elites": " ".join(map(str, elites))}


def obs_names(cfg, env):
    names, _ = known_names(cfg.overrides.env)
    return names or [f"obs_{i}" for i in range(env.observation_space.shape[0])]


def report(csv_file: pathlib.Path, out: pathlib.Path) -> None:
    """The plot and the table (median [min, max] over seeds, per model and size) from the CSV."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = _common.read_rows(csv_file)
    models, sizes = sorted({r["model"] for r in rows}), sorted({int(r["size"]) for r in rows})

    def values(model, size):
        return [float(r["mse"]) for r in rows if r["model"] == model and int(r["size"]) == size]

    fig, ax = plt.subplots(figsize=(5, 3.6), dpi=90)
    for model in models:
        ns = [n for n in sizes if values(model, n)]
        ax.plot(ns, [np.median(values(model, n)) for n in ns], marker="o", label=f"{model} (median)")
        ax.fill_between(ns, [min(values(model, n)) for n in ns], [max(values(model, n)) for n in ns], alpha=0.2)
    ax.set(xscale="log", yscale="log", xlabel="training transitions (random policy)",
           ylabel="model error L (MSE, mean over dims)", title="model error (band: min-max over seeds)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "model_error.png")
    table = _common.markdown_table(["transitions", *models],
                                   [[n, *(_common.median_range(values(m, n)) for m in models)] for n in sizes])
    (out / "model_error_summary.md").write_text(table)
    print(table + f"wrote {out / 'model_error.png'}")


def main() -> None:
    args = parse_args()
    csv_path = args.out / "model_error.csv"
    if not args.plot_only:
        torch.set_num_threads(args.torch_threads)
        print(f"torch threads {torch.get_num_threads()}")
        args.out.mkdir(parents=True, exist_ok=True)
        done = {(r["model"], int(r["size"]), int(r["seed"])) for r in _common.read_rows(csv_path)}
        eval_batch = evaluation_set(args)
        for model_name in args.models:
            for seed in args.seeds:
                for size in args.sizes:
                    if (args.label or model_name, size, seed) not in done:
                        row = measure(args, model_name, size, seed, eval_batch)
                        _common.append_rows(csv_path, [row], [k for k in row])
                        print(row, flush=True)
    report(csv_path, args.out)


if __name__ == "__main__":
    main()
