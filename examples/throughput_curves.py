"""Learning curves of two training configs over several seeds (the throughput issue's check).

    python examples/throughput_curves.py --out runs/curves \
        --config before=examples/train-before.toml --config after= --seeds 0 1 2

Each ``NAME=PATH`` trains with that TOML (empty: today's defaults; PPO unless it names another
``algo``) for ``--steps`` env steps per seed on ``--case`` / ``--scenario``, into
``OUT/NAME/seed-S``. Prints one markdown table (steps/s, final reward = mean of the last 10 %
of episodes, steps to the level the *first* config's median final reward reaches at 95 % of
its improvement, or ``--level``) and writes ``OUT/curves.png`` (smoothed episode reward
against env steps, one line per run).
"""

# ruff: noqa: T201  (a script: it prints its table)
from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from gridresponder.agents.config import load_config  # noqa: E402
from gridresponder.agents.curves import (  # noqa: E402
    final_reward,
    read_curve,
    steps_to_level,
    target_level,
)
from gridresponder.agents.train import train  # noqa: E402


def main() -> None:
    """Train every config on every seed (or reuse finished runs), print the table, plot."""
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--out", required=True)
    ap.add_argument(
        "--config", action="append", required=True, help="NAME=PATH (PATH may be empty)"
    )
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--case", default="wscc9")
    ap.add_argument("--scenario", default="dos-battery1")
    ap.add_argument(
        "--level",
        type=float,
        default=None,
        help="reward level for 'steps to' (default: 95 %% of the first config's improvement)",
    )
    args = ap.parse_args()
    out = Path(args.out)
    runs: dict[str, list[tuple[int, Path, float]]] = {}
    algos: set[str] = set()
    for spec in args.config:
        name, _, path = spec.partition("=")
        for seed in args.seeds:
            cfg = load_config(path or None, case=args.case, scenario=args.scenario,
                              total_steps=args.steps, seed=seed)  # fmt: skip
            run_dir = out / name / f"seed-{seed}"
            if (run_dir / "model.json").exists():
                meta = json.loads((run_dir / "model.json").read_text(encoding="utf-8"))
                sps = float(meta["steps_per_s"])
            else:
                sps = train(cfg, run_dir, progress=False).steps_per_s
            runs.setdefault(name, []).append((seed, run_dir, sps))
            algos.add(cfg.algo.upper())
    first = next(iter(runs))
    level = args.level
    if level is None:
        level = statistics.median(target_level(read_curve(d)) for _, d, _ in runs[first])
    print(f"| config | seed | steps/s | final reward | steps to {level:.4f} |")
    print("|---|---|---|---|---|")
    fig, ax = plt.subplots(figsize=(7, 4))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, (name, items) in enumerate(runs.items()):
        for seed, d, sps in items:
            c = read_curve(d)
            hit = steps_to_level(c, level)
            steps = "never" if hit is None else str(hit)
            print(f"| {name} | {seed} | {sps:.0f} | {final_reward(c):.4f} | {steps} |")
            ax.plot(c.timesteps, c.smoothed(50), color=colours[k % len(colours)], lw=1,
                    label=name if seed == items[0][0] else None)  # fmt: skip
    ax.axhline(level, color="grey", ls=":", lw=1)
    if level < 0:
        ax.set_ylim(5 * level, 0)  # the approach to the final reward, not the first episodes
    ax.set_xlabel("env steps")
    ax.set_ylabel("episode reward (50-episode mean)")
    algo = "/".join(sorted(algos))
    ax.set_title(f"{algo} {args.case} / {args.scenario}, seeds {', '.join(map(str, args.seeds))}")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "curves.png", dpi=120)


if __name__ == "__main__":
    main()
