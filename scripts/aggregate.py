"""One table and one plot from Hydra sweep folders of stock PETS runs (`mbrl-symbolic -m ...`).

Finds every `results.csv` under the folders of `measure.folders`, reads each job's overrides from
its `.hydra/overrides.yaml`, and groups jobs by the overrides that differ between jobs, `seed` aside.
Per job: episodes, env steps, first and best episode reward, and the env step at whose end an
episode first reached `measure.threshold`; per group: those over seeds. Writes `<out>/sweep_jobs.csv`,
`<out>/sweep_summary.csv`, `<out>/sweep_summary.md` and `<out>/sweep.png` (episode reward against
env steps, one colour per group, one line per seed).

    .venv/bin/python scripts/aggregate.py measure.folders=exp/pets/default/cartpole_continuous/2026.12.13/101500

With `measure.script=<script>`, the folders are instead the `measure.out` folders of a Hydra-run
experiment script (scripts/_sweep.py), and their rows, joined, go through that script's own
summary (what its Summary callback writes when a multirun ends):

    .venv/bin/python scripts/aggregate.py measure.script=model_error \
        measure.folders=[exp/model_error,exp/model_error_more] measure.out=exp/model_error_all

Settings: scripts/conf/aggregate.yaml (`measure.*`); it writes no run folder of its own.
"""
import csv
import importlib
import math
import pathlib
import statistics
from typing import Dict, List

import hydra
import omegaconf
import yaml

import _common
import _sweep

JOB_FIELDS = ["group", "seed", "episodes", "env_steps", "first_reward", "best_reward", "last_reward",
              "first_solved_step", "dir"]


def read_jobs(sweep_dirs: List[pathlib.Path], threshold: float) -> List[Dict]:
    jobs = []
    for sweep_dir in sweep_dirs:
        files = sorted(sweep_dir.rglob("results.csv"))
        if not files:
            raise SystemExit(f"no results.csv under {sweep_dir}; pass the folder a `mbrl-symbolic -m ...` run printed.")
        for path in files:
            overrides_file = path.parent / ".hydra" / "overrides.yaml"
            if not overrides_file.exists():
                raise SystemExit(f"{path} has no .hydra/overrides.yaml next to it: is its folder a Hydra run folder?")
            overrides = dict(o.lstrip("+").split("=", 1) for o in yaml.safe_load(overrides_file.read_text()) or [])
            curve = [(float(r["env_step"]), float(r["episode_reward"])) for r in _common.read_rows(path)]
            solved = [step for step, reward in curve if reward >= threshold]
            jobs.append({
                "overrides": overrides, "seed": overrides.get("seed", "default"), "episodes": len(curve),
                "env_steps": int(curve[-1][0]) if curve else 0,
                "first_reward": curve[0][1] if curve else math.nan,
                "best_reward": max((r for _, r in curve), default=math.nan),
                "last_reward": curve[-1][1] if curve else math.nan,
                "first_solved_step": int(solved[0]) if solved else "", "curve": curve, "dir": str(path.parent),
            })
    return jobs


def group_jobs(jobs: List[Dict]) -> str:
    """Sets each job's group (the swept keys other than seed); returns the overrides all jobs share."""
    keys = sorted({k for j in jobs for k in j["overrides"]})
    swept = [k for k in keys if k != "seed" and len({j["overrides"].get(k) for j in jobs}) > 1]
    for job in jobs:
        job["group"] = " ".join(f"{k}={job['overrides'].get(k, '-')}" for k in swept) or "(all jobs)"
    return " ".join(f"{k}={jobs[0]['overrides'][k]}" for k in keys
                    if k not in swept and k != "seed" and all(k in j["overrides"] for j in jobs))


def summarise(jobs: List[Dict]) -> List[Dict]:
    summary = []
    for group in sorted({j["group"] for j in jobs}):
        members = [j for j in jobs if j["group"] == group]
        solved = [j["first_solved_step"] for j in members if j["first_solved_step"] != ""]
        summary.append({
            "group": group, "seeds": len(members),
            "median_first_reward": statistics.median(j["first_reward"] for j in members),
            "median_best_reward": statistics.median(j["best_reward"] for j in members),
            "min_best_reward": min(j["best_reward"] for j in members),
            "max_best_reward": max(j["best_reward"] for j in members),
            "solved_seeds": len(solved),
            # Unsolved seeds count as infinitely late, so the median is honest about failures.
            "median_first_solved_step": statistics.median(solved + [math.inf] * (len(members) - len(solved))),
        })
    return summary


def plot(jobs: List[Dict], threshold: float, png: pathlib.Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.6), dpi=90)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, group in enumerate(sorted({j["group"] for j in jobs})):
        for i, job in enumerate(j for j in jobs if j["group"] == group):
            steps, rewards = zip(*job["curve"]) if job["curve"] else ((), ())
            ax.plot(steps, rewards, marker=".", color=colours[k % len(colours)], alpha=0.8,
                    label=group if i == 0 else None)
    ax.axhline(threshold, color="0.5", ls="--", lw=0.8)
    ax.set(xlabel="env steps (end of episode)", ylabel="episode reward", title="episode rewards, one line per seed")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(png)


def main(cfg: omegaconf.DictConfig) -> None:
    m = cfg.measure
    # One folder as a plain value, several as a list.
    folders = [m.folders] if isinstance(m.folders, str) else list(m.folders)
    folders = [pathlib.Path(hydra.utils.to_absolute_path(str(f))) for f in folders]
    out = pathlib.Path(hydra.utils.to_absolute_path(m.out)) if m.out else folders[0]
    if m.script:
        rows = [row for folder in folders for row in _sweep.read_rows(folder)]
        if not rows:
            raise SystemExit(f"no rows under {', '.join(map(str, folders))}/rows: pass the measure.out folders "
                             f"of `{m.script}.py -m ...` runs.")
        out.mkdir(parents=True, exist_ok=True)
        importlib.import_module(m.script).summarise(rows, out)
        return
    jobs = read_jobs(folders, m.threshold)
    shared = group_jobs(jobs)
    summary = summarise(jobs)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "sweep_jobs.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=JOB_FIELDS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(jobs)
    with open(out / "sweep_summary.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(summary[0]))
        writer.writeheader()
        writer.writerows(summary)
    table = []
    for row in summary:
        members = [j for j in jobs if j["group"] == row["group"]]
        table.append([row["group"], _common.median_range([j["first_reward"] for j in members], "{:.1f}"),
                      _common.median_range([j["best_reward"] for j in members], "{:.1f}"),
                      f"{row['solved_seeds']}/{row['seeds']}", row["median_first_solved_step"]])
    text = f"Common overrides: `{shared or '(none)'}`\n\n" + _common.markdown_table(
        ["group", "first episode reward", "best episode reward", "seeds solved",
         "median env step of the first solved episode"], table)
    (out / "sweep_summary.md").write_text(text)
    print(text)
    plot(jobs, m.threshold, out / "sweep.png")
    print(f"wrote {out / 'sweep_summary.csv'} and {out / 'sweep.png'}")


if __name__ == "__main__":
    _sweep.app("aggregate", main)
