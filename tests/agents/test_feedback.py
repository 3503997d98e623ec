"""Operator feedback into learning: rejections from the event store, penalty, fine-tuning."""

import json

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from gridresponder.agents.config import make_config
from gridresponder.agents.envs import TapDelta
from gridresponder.agents.feedback import (
    FeedbackPenalty,
    FeedbackSettings,
    Rejection,
    commands,
    in_neighbourhood,
    read_rejections,
    rejection_from_row,
    to_env_action,
)
from gridresponder.agents.finetune import feedback_check
from gridresponder.agents.policy import load_agent
from gridresponder.agents.train import train
from gridresponder.cli import commands_agents
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError
from gridresponder.respond.events import PlanItem, PredictedEffect, Why
from gridresponder.respond.store import EventStore

BASE = {
    "case": "wscc9",
    "scenario": "normal",
    "n_envs": 2,
    "n_steps": 32,
    "batch_size": 64,
    "n_epochs": 4,
    "net_arch": (16, 16),
    "total_steps": 256,
}
# every state and hour is "similar": the test controls the neighbourhood
WIDE = ("--feedback-radius-pu", "10", "--feedback-hours", "12")
DAYS = (4, 9)


def _app() -> typer.Typer:
    app = typer.Typer()
    commands_agents.register(app)
    return app


def _make_db(path, device: str, value: float, vm: list[float], hour: int = 12) -> int:
    """One run, one plan of one command, rejected, as the response engine would store them."""
    store = EventStore.open(path)
    run = store.start_run("wscc9", "normal")
    buses = list(range(1, len(vm) + 1))
    store.append_event(run, hour, "measurements", {"vm_pu": vm, "bus_numbers": buses})
    store.append_event(run, hour, "assessment", {"normal": False, "violated_buses": []})
    eff = PredictedEffect(tuple(vm), tuple(vm), 1.0, 1.0, 0, 0, tuple(buses))
    item = PlanItem(device, value, f"Set {device}", eff, Why("critical", 0.1))
    plan = store.add_plan(run, hour, [item], eff, offered=True, check="check passed")
    assert plan is not None
    store.decide_plan(plan.id, False, "alice", "crew working at that bank")
    (rec,) = store.plan_recommendations(plan.id)
    store.close()
    return rec.id


def test_feedback_is_one_row_per_refused_command(tmp_path) -> None:
    """A rejected plan refuses each of its commands; an approval refuses only the dropped."""
    db = tmp_path / "events.db"
    store = EventStore.open(db)
    run = store.start_run("wscc9", "normal")
    vm = [1.0] * 9
    eff = PredictedEffect(tuple(vm), tuple(vm), 1.0, 1.0, 0, 0, tuple(range(1, 10)))

    def plan_of(hour: int, *devices: tuple[str, float]) -> int:
        store.append_event(
            run, hour, "measurements", {"vm_pu": vm, "bus_numbers": list(range(1, 10))}
        )
        items = [PlanItem(d, v, f"Set {d}", eff, Why("critical", 0.1)) for d, v in devices]
        plan = store.add_plan(run, hour, items, eff, offered=True, check="check passed")
        assert plan is not None
        return plan.id

    rejected = plan_of(3, ("Capacitor 1", 1.0), ("Capacitor 2", 1.0))
    store.decide_plan(rejected, False, "alice", "crew on site")
    approved = plan_of(4, ("Capacitor 1", 0.0), ("Capacitor 2", 0.0))
    cap2 = store.plan_recommendations(approved)[1].id
    store.decide_plan(approved, True, "bob", "bank 2 tagged out", drop=[cap2])
    store.close()
    got = sorted((r.hour, r.device, r.value, r.reason) for r in read_rejections(db, "wscc9"))
    assert got == [
        (3, "Capacitor 1", 1.0, "crew on site"),
        (3, "Capacitor 2", 1.0, "crew on site"),
        (4, "Capacitor 2", 0.0, "bank 2 tagged out"),
    ]


def test_rejection_from_row_reorders_buses_and_skips_missing() -> None:
    state = {"measurements": {"vm_pu": [1.02, 0.98], "bus_numbers": [2, 1]}}
    rej = rejection_from_row(state, {"device": "Capacitor 1", "value": 1}, 25, [1, 2])
    assert rej == Rejection("Capacitor 1", 1.0, 1, (0.98, 1.02))
    assert rejection_from_row({"measurements": None}, {"device": "x", "value": 0}, 0, [1]) is None


def test_neighbourhood_and_commanded_value() -> None:
    s = FeedbackSettings(radius_pu=0.05, hour_window=1)
    rej = Rejection("Capacitor 2", 1.0, 23, (1.0, 1.0))
    assert in_neighbourhood(rej, [1.02, 1.03], 0, s)  # circular hours: 23 ± 1 holds 0
    assert not in_neighbourhood(rej, [1.02, 1.03], 21, s)
    assert not in_neighbourhood(rej, [1.05, 1.05], 23, s)
    env = VoltVarEnv("wscc9", "normal")
    env.reset(seed=0)
    a = env.hold_action().copy()
    a[1] = 1
    assert commands(env, rej, a)
    a[1] = 0
    assert not commands(env, rej, a)


def test_to_env_action_expands_tap_deltas() -> None:
    env = VoltVarEnv("wscc9", "normal")
    env.reset(seed=0)
    view = TapDelta(env, 2)
    hold = env.hold_action()
    delta = hold.copy()
    delta[2:5] = 2  # taps: "hold" is the middle choice
    np.testing.assert_array_equal(to_env_action(view, delta), hold)


def test_penalty_wrapper_subtracts_per_commanded_rejection() -> None:
    env = VoltVarEnv("wscc9", "normal")
    env.reset(seed=0)
    rej = Rejection("Capacitor 1", 1.0, 0, tuple(env.last_vm()))
    view = FeedbackPenalty(env, [rej], FeedbackSettings(penalty=5.0))
    a = env.hold_action().copy()
    a[0] = 1
    _, r, *_, info = view.step(a)
    assert info["feedback_commanded"] == 1 and float(r) < -4.0
    with pytest.raises(InputError):
        FeedbackPenalty(env, [Rejection("Nope", 1.0, 0, ())], FeedbackSettings())


def test_finetune_stops_the_rejected_action(tmp_path) -> None:
    """End to end: store → read_rejections → train --feedback → evaluate --feedback."""
    base = tmp_path / "base"
    train(make_config(BASE), base)
    agent = load_agent(base)
    # the device/value the base policy commands most often: that is what the operator rejects
    env = VoltVarEnv("wscc9", "normal")
    obs, _ = env.reset(seed=0, options={"day": DAYS[0]})
    agent.reset(env)
    vm = [float(v) for v in env.last_vm()]
    device, value = "Capacitor 1", float(agent.act(obs, env)[0])
    _make_db(tmp_path / "events.db", device, value, vm)
    rejections = read_rejections(tmp_path / "events.db", "wscc9")
    assert [(r.device, r.value, r.hour) for r in rejections] == [(device, value, 12)]
    wide = FeedbackSettings(radius_pu=10.0, hour_window=12)
    before = feedback_check(agent, rejections, DAYS, wide)
    assert before.near_hours == 48 and before.rate > 0.5

    ft = tmp_path / "ft"
    db = str(tmp_path / "events.db")
    args = ["train", "--feedback", db, "--model", str(base), "--out", str(ft),
            "--total-steps", "3072", "--feedback-penalty", "1.0", *WIDE, "--json"]  # fmt: skip
    res = CliRunner().invoke(_app(), args)
    assert res.exit_code == 0, res.output
    meta = json.loads((ft / "model.json").read_text())
    assert meta["fine_tuned_from"] == str(base) and meta["feedback"]["rejections"] == 1

    res = CliRunner().invoke(_app(), ["evaluate", "--model", str(ft), "--case", "wscc9",
                                      "--days", "2", "--feedback", str(tmp_path / "events.db"),
                                      *WIDE, "--json"])  # fmt: skip
    assert res.exit_code == 0, res.output
    fb = json.loads(res.output)["feedback"]
    assert fb["base"]["rate"] > 0.5
    assert fb["model"]["rate"] < 0.2 < fb["base"]["rate"]


def test_read_rejections_errors(tmp_path) -> None:
    with pytest.raises(InputError):
        read_rejections(tmp_path / "missing.db", "wscc9")
    (tmp_path / "junk.db").write_bytes(b"not sqlite at all" * 10)
    with pytest.raises(InputError):
        read_rejections(tmp_path / "junk.db", "wscc9")
