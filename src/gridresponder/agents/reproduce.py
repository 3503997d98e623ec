"""``gridresponder reproduce``: train the paper's runs, draw Figs. 3, 4, 7, 8, 9, summarize.

Runs (each into ``out/runs/<key>``; a finished run there is reused, not retrained):

* WSCC-9 ``normal`` and ``dos-battery1``, PPO and A2C → Fig. 3 (reward curves), Fig. 4
  (heatmap of the PPO agent under DoS on a held-out day).
* IEEE-24 ``uc2`` PPO and A2C, with and without RID → Fig. 7 (curves), Fig. 8 (heatmap),
  Fig. 9 (per-bus voltages over training); ``uc1`` likewise for the RID step savings.

Every agent is evaluated against the baselines on held-out days; ``summary.md`` holds the
tables, the steps each run needed to reach 95 % of its final reward (:mod:`curves`) and
what RID saved.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gridresponder.agents.config import make_config
from gridresponder.agents.curves import (
    final_reward,
    read_curve,
    steps_to_fraction,
    steps_to_level,
    target_level,
)
from gridresponder.agents.evaluate import METRICS
from gridresponder.agents.evaluate_agent import evaluate_agent, evaluation_days
from gridresponder.agents.figures import (
    plot_bus_voltages,
    plot_heatmap,
    plot_reward_curves,
    rollout_day,
)
from gridresponder.agents.policy import load_agent
from gridresponder.agents.train import train
from gridresponder.env.voltvar import VoltVarEnv

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Budget:
    """Training and evaluation budget of a reproduce run.

    Attributes:
        wscc9_steps: training steps per WSCC-9 run.
        ieee24_steps: training steps per IEEE-24 run.
        eval_days: held-out days per evaluation.
        uc1: also train the UC1 runs (RID savings on both use cases).
        overrides: extra config values for every run (e.g. smaller rollouts when quick).
    """

    wscc9_steps: int
    ieee24_steps: int
    eval_days: int
    uc1: bool
    overrides: tuple[tuple[str, Any], ...] = ()


# FULL fits about 40 minutes on the 2 shared CPU cores here (measured under load: WSCC-9
# PPO ~1000-1500 and A2C ~2400 steps/s; IEEE-24 PPO ~800, A2C ~1500; ~20 s of evaluation per
# run): 4 x 100k WSCC-9 + 8 x 200k IEEE-24 steps. The paper trains longer.
FULL = Budget(wscc9_steps=100_000, ieee24_steps=200_000, eval_days=20, uc1=True)
QUICK = Budget(wscc9_steps=1_536, ieee24_steps=1_536, eval_days=2, uc1=False,
               overrides=(("n_envs", 4), ("n_steps", 32), ("batch_size", 64), ("n_epochs", 2),
                          ("checkpoint_every_steps", 100_000)))  # fmt: skip


def _runs(b: Budget) -> list[tuple[str, dict[str, Any]]]:
    runs = []
    for scen in ("normal", "dos-battery1"):
        for algo in ("ppo", "a2c"):
            runs.append((f"wscc9-{scen}-{algo}", {"case": "wscc9", "scenario": scen,
                         "algo": algo, "total_steps": b.wscc9_steps}))  # fmt: skip
    for scen in ("uc2", "uc1") if b.uc1 else ("uc2",):
        for algo in ("ppo", "a2c"):
            for rid in (False, True):
                key = f"ieee24-{scen}-{algo}{'-rid' if rid else ''}"
                runs.append((key, {"case": "ieee24", "scenario": scen, "algo": algo,
                             "rid": rid, "total_steps": b.ieee24_steps}))  # fmt: skip
    return runs


def reproduce(
    out_dir: str | Path, *, quick: bool = False, progress: bool = False
) -> dict[str, Any]:
    """Train (or reuse) every run, evaluate, draw the figures, write ``summary.md``.

    Returns:
        ``{"figures": [paths], "summary": path, "runs": {key: {...}}, "rid_savings": {...}}``.
    """
    b = QUICK if quick else FULL
    out = Path(out_dir)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    runs: dict[str, dict[str, Any]] = {}
    for key, values in _runs(b):
        run = out / "runs" / key
        cfg = make_config({**dict(b.overrides), **values})
        if not (run / "model.json").exists():
            logger.info("training %s", key)
            train(cfg, run, resume=(run / "checkpoints" / "latest.json").exists(),
                  progress=progress, command=f"gridresponder reproduce --out {out}")  # fmt: skip
        meta = json.loads((run / "model.json").read_text(encoding="utf-8"))
        ev = evaluate_agent(run, cfg.case, scenario=cfg.scenario, days=b.eval_days,
                            yardsticks=("noop", "rule", "greedy"))  # fmt: skip
        curve = read_curve(run)
        window = max(5, min(50, len(curve.reward) // 10))
        runs[key] = {
            "run": run, "curve": curve, "eval": ev["policies"], "days": ev["days"],
            "wall_time_s": meta["wall_time_s"], "num_timesteps": meta["num_timesteps"],
            "steps_to_95": steps_to_fraction(curve, 0.95, window), "window": window,
            "rid": meta.get("rid"),
        }  # fmt: skip
    fig_dir = out
    figs: list[Path] = []
    w = _plot_window(runs["wscc9-normal-ppo"])
    figs.append(plot_reward_curves(
        {sc: {a.upper(): runs[f"wscc9-{sc}-{a}"]["curve"] for a in ("ppo", "a2c")}
         for sc in ("normal", "dos-battery1")},
        fig_dir / "fig3_wscc9_rewards.png",
        "Fig. 3: WSCC-9, PPO vs A2C (normal / DoS on Battery 1)",
        w, {sc: {"greedy (held-out)": runs[f"wscc9-{sc}-ppo"]["eval"]["greedy"]["mean_reward"]}
            for sc in ("normal", "dos-battery1")},
    ))  # fmt: skip
    figs.append(
        _heatmap(
            runs["wscc9-dos-battery1-ppo"]["run"],
            "wscc9",
            "dos-battery1",
            fig_dir / "fig4_wscc9_heatmap.png",
            "Fig. 4: WSCC-9 under DoS, PPO",
        )
    )
    uc2 = {k.removeprefix("ieee24-uc2-").upper(): r for k, r in runs.items()
           if k.startswith("ieee24-uc2-")}  # fmt: skip
    figs.append(plot_reward_curves(
        {"UC2": {k: r["curve"] for k, r in uc2.items()}}, fig_dir / "fig7_ieee24_uc2_rewards.png",
        "Fig. 7: IEEE-24 UC2, PPO and A2C with/without RID", _plot_window(runs["ieee24-uc2-ppo"]),
        {"UC2": {"greedy (held-out)": runs["ieee24-uc2-ppo"]["eval"]["greedy"]["mean_reward"]}},
    ))  # fmt: skip
    figs.append(
        _heatmap(
            runs["ieee24-uc2-ppo"]["run"],
            "ieee24",
            "uc2",
            fig_dir / "fig8_ieee24_heatmap.png",
            "Fig. 8: IEEE-24 UC2, PPO",
        )
    )
    figs.append(
        plot_bus_voltages(
            {k: r["run"] for k, r in uc2.items()},
            fig_dir / "fig9_ieee24_uc2_voltages.png",
            "Fig. 9: IEEE-24 UC2 bus voltages during training",
            window=_plot_window(runs["ieee24-uc2-ppo"]),
        )
    )
    savings = _rid_savings(runs)
    summary = _write_summary(out / "summary.md", runs, savings, b, figs)
    return {
        "figures": [str(p) for p in figs],
        "summary": str(summary),
        "runs": {k: {"eval": r["eval"], "days": r["days"], "wall_time_s": r["wall_time_s"],
                     "num_timesteps": r["num_timesteps"], "steps_to_95": r["steps_to_95"]}
                 for k, r in runs.items()},
        "rid_savings": savings,
    }  # fmt: skip


def _plot_window(run: dict[str, Any]) -> int:
    """Smoothing of the drawn curves (episodes): ~1/40 of the run, at least its 95 % window.

    Day-to-day load changes make single episodes noisy; the steps-to-95 % counts keep their
    own (shorter) window.
    """
    return max(int(run["window"]), len(run["curve"].reward) // 40)


def _heatmap(run: Path, case: str, scenario: str, path: Path, title: str) -> Path:
    agent = load_agent(run)
    env = VoltVarEnv(case, scenario, days=evaluation_days("test", 1, agent), **agent.env_kwargs())
    trace = rollout_day(env, agent, evaluation_days("test", 3, agent)[1], seed=0)
    return plot_heatmap(trace, path, title, env.case.spec.vm_min_pu, env.case.spec.vm_max_pu)


def _rid_savings(runs: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Steps to 95 % of each run's own final reward, and to the non-RID run's 95 % level.

    A run that converges to a worse reward reaches 95 % of its *own* improvement sooner, so
    the second count (``with_rid_to_full_level``: when the RID run reaches the level the
    full run needed ``without_rid`` steps for; None = never) is the honest saving.
    """
    out: dict[str, dict[str, Any]] = {}
    for scen in ("uc1", "uc2"):
        for algo in ("ppo", "a2c"):
            full, red = runs.get(f"ieee24-{scen}-{algo}"), runs.get(f"ieee24-{scen}-{algo}-rid")
            if full is None or red is None:
                continue
            a, r = full["steps_to_95"], red["steps_to_95"]
            level = target_level(full["curve"], 0.95, full["window"])
            out[f"{scen}-{algo}"] = {
                "without_rid": a,
                "with_rid": r,
                "saved": None if a is None or r is None else a - r,
                "final_without_rid": final_reward(full["curve"]),
                "final_with_rid": final_reward(red["curve"]),
                "with_rid_to_full_level": steps_to_level(red["curve"], level, full["window"]),
            }
    return out


def _write_summary(
    path: Path, runs: dict[str, dict[str, Any]], savings: dict[str, dict[str, Any]],
    b: Budget, figs: list[Path],
) -> Path:  # fmt: skip
    lines = ["# Reproduction of the paper's RL results", "",
             f"Budget: {b.wscc9_steps} steps per WSCC-9 run, {b.ieee24_steps} per IEEE-24 run, "
             f"{b.eval_days} held-out days per evaluation (same days and seeds for every policy).",
             "", "## Figures", ""]  # fmt: skip
    lines += [f"![{p.stem}]({p.name})" for p in figs]
    lines += ["", "## Overview: agent vs the search baseline (held-out per-day means)", "",
              "| run | agent reward | greedy reward | agent violations | greedy violations "
              "| training s | steps to 95 % |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for key, r in runs.items():
        ag, se = r["eval"]["agent"], r["eval"]["greedy"]
        lines.append(f"| {key} | {ag['mean_reward']:.4f} | {se['mean_reward']:.4f} | "
                     f"{ag['violations']:.3g} | {se['violations']:.3g} | "
                     f"{r['wall_time_s']:.0f} | {r['steps_to_95']} |")  # fmt: skip
    lines += ["", "## Held-out evaluation (per-day means)", ""]
    for key, r in runs.items():
        lines += [f"### {key}", "",
                  f"{r['num_timesteps']} steps in {r['wall_time_s']:.0f} s; steps to 95 % of the "
                  f"final training reward: {r['steps_to_95']}", "",
                  "| policy | " + " | ".join(METRICS) + " |",
                  "|---" * (len(METRICS) + 1) + "|"]  # fmt: skip
        for name, m in r["eval"].items():
            lines.append(f"| {name} | " + " | ".join(f"{m[k]:.4g}" for k in METRICS) + " |")
        lines.append("")
    lines += [
        "## RID step savings (steps to 95 % of the final reward)",
        "",
        "Each run's own 95 % (of its improvement from the first episodes to its last 10 %), and",
        "the steps the RID run needs to reach the *non-RID* run's 95 % level (the honest saving:",
        "a run converging lower reaches its own 95 % sooner).",
        "",
        "| run | without RID | with RID | saved | final reward w/o / with RID "
        "| RID run to the non-RID level |",
        "|---|---|---|---|---|---|",
    ]
    for k, s in savings.items():
        wo, wi = s["without_rid"], s["with_rid"]
        pct = "" if wo is None or wi is None or wo == 0 else f" ({100 * (wo - wi) / wo:.0f} %)"
        lvl = s["with_rid_to_full_level"]
        lines.append(f"| {k} | {wo} | {wi} | {s['saved']}{pct} | "
                     f"{s['final_without_rid']:.4f} / {s['final_with_rid']:.4f} | "
                     f"{'never' if lvl is None else lvl} |")  # fmt: skip
    lines += ["", "## RID reduction of the agent's spaces", "",
              "| run | acting | monitored buses | action space −% | state space −% | taps |",
              "|---|---|---|---|---|---|"]  # fmt: skip
    for key, r in runs.items():
        spec = r.get("rid")
        if spec:
            lines.append(f"| {key} | {len(spec['acting'])} | {len(spec['monitored_buses'])} | "
                         f"{spec['action_space_reduction_percent']:.1f} | "
                         f"{spec['state_space_reduction_percent']:.1f} | "
                         f"{spec.get('taps', 'excluded')} |")  # fmt: skip
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
