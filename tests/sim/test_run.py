"""A day of the engine against the plant, scored from the plant's log."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gridresponder.cases import load_case
from gridresponder.cases.calendar import TEST_DAYS
from gridresponder.cases.scenarios import get_scenario
from gridresponder.respond.store import EventStore
from gridresponder.sim.run import RunConfig, no_control_day, run_day
from gridresponder.sim.score import event_names, is_limit_alert

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "scenarios"


@pytest.fixture(scope="module")
def dos_day(tmp_path_factory: pytest.TempPathFactory):
    store = EventStore.open(tmp_path_factory.mktemp("run") / "s.sqlite")
    cfg = RunConfig(case="wscc9", scenario="dos-battery1", day=TEST_DAYS[0], auto_apply=True)
    return run_day(cfg, store), store


def test_dos_day_is_scored_from_the_truth(dos_day) -> None:
    result, store = dos_day
    s = result.summary
    case = load_case("wscc9")
    # the figures are the plant's: recount them from the voltage tables independently
    lo, hi = case.spec.vm_min_pu, case.spec.vm_max_pu
    bad = (result.vm_with < lo - 1e-6) | (result.vm_with > hi + 1e-6) | ~np.isfinite(result.vm_with)
    assert s.violations_with_engine == int(bad.sum())
    assert s.violations_with_engine <= s.violations_without_engine
    # the engine learned of the DoS from its own timeouts: at most one command lost per onset
    assert s.commands_to_unreachable <= 1
    assert s.detection_delays_hours[0] is not None and s.detection_delays_hours[0] <= 1
    # policy auto: wscc9 ships a case policy, so its candidates are in the running
    assert s.policy_used and set(s.policy_used) <= {"greedy", "pretrained", "pretrained+greedy"}
    assert s.commands_delivered <= s.commands_sent
    # the engine never commanded Battery 1 after it found it unreachable
    found = next(r.hour for r in result.hours if "Battery 1" in r.unreachable)
    later = [r for r in result.hours if r.hour > found and "Battery 1" in r.commands]
    assert not later


def test_no_control_day_leaves_every_device_at_neutral() -> None:
    case = load_case("wscc9")
    plant = no_control_day(case, get_scenario("wscc9", "normal"), TEST_DAYS[0], 0)
    assert len(plant.log.hours) == 24
    assert not plant.log.commands
    for t in plant.log.hours:
        assert all(v == 0 for k, v in t.settings.items() if not k.startswith("Battery"))


def test_event_names_and_limit_alerts() -> None:
    case = load_case("ieee24")
    uc2 = get_scenario("ieee24", "uc2")
    names = [event_names(case, e) for e in uc2.events]
    assert any("24-3" in n for n in names[1])
    assert is_limit_alert({"source": "state", "claims": "limits", "msg": "2 buses out"})
    assert not is_limit_alert({"source": "master", "claims": "disturbance", "msg": "x"})


@pytest.mark.parametrize(
    ("case", "scenario"),
    [
        ("wscc9", "wscc9-dos-oltc28.toml"),
        ("wscc9", "wscc9-measurement-injection.toml"),
        ("ieee24", "ieee24-injection.toml"),
    ],
)
def test_scenario_files_run_end_to_end(tmp_path: Path, case: str, scenario: str) -> None:
    store = EventStore.open(tmp_path / "s.sqlite")
    cfg = RunConfig(case=case, scenario=str(EXAMPLES / scenario), day=TEST_DAYS[1], auto_apply=True)
    s = run_day(cfg, store).summary
    assert len(s.detection_delays_hours) == len(get_scenario(case, str(EXAMPLES / scenario)).events)
    # every example's event is named by an alert at its onset hour, and nothing is sent blind
    assert all(d is not None and d <= 1 for d in s.detection_delays_hours)
    assert s.commands_to_unreachable == 0
    assert s.violations_with_engine <= s.violations_without_engine
    json.dumps(s.to_dict())


def test_a_day_with_no_converged_plant_hour_is_scored_and_stored(tmp_path: Path) -> None:
    """wscc9's generator 2 islanded all day: every plant hour diverges; the day still ends."""
    path = tmp_path / "island.toml"
    path.write_text(
        'name = "island-gen2"\n[[event]]\nkind = "outage"\nelement = "trafo"\n'
        "buses = [8, 2]\nstart_hour = 0\nend_hour = 24\n",
        encoding="utf-8",
    )
    store = EventStore.open(tmp_path / "s.sqlite")
    s = run_day(RunConfig(case="wscc9", scenario=str(path), day=TEST_DAYS[0]), store).summary
    n_bus = len(load_case("wscc9").net.bus)
    assert s.violations_with_engine == s.violations_without_engine == 24 * n_bus
    assert np.isnan(s.loss_ratio_with_engine) and np.isnan(s.loss_ratio_without_engine)
    report = store.latest(s.run_id, "report")
    assert report is not None
    assert report.payload["loss_ratio_with_engine"] is None  # JSON has no NaN: null
    assert report.payload["violations_with_engine"] == 24 * n_bus


def test_a_training_day_warns(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    from gridresponder.cases.calendar import TRAIN_DAYS

    store = EventStore.open(tmp_path / "s.sqlite")
    with caplog.at_level("WARNING", logger="gridresponder.sim.run"):
        run_day(RunConfig(case="wscc9", scenario="normal", day=TRAIN_DAYS[0]), store)
    assert any("training day" in r.message for r in caplog.records)
    caplog.clear()
    with caplog.at_level("WARNING", logger="gridresponder.sim.run"):
        run_day(RunConfig(case="wscc9", scenario="normal", day=TEST_DAYS[0]), store)
    assert not any("training day" in r.message for r in caplog.records)


def test_false_alerts_allow_one_hour_for_the_traffic_just_read() -> None:
    from gridresponder.plant.records import HourTruth, PlantLog
    from gridresponder.respond.events import Event
    from gridresponder.sim.score import false_and_band_alerts

    log = PlantLog(natures=("cyber",))
    for h in range(24):
        active = (0,) if 3 <= h < 6 else ()
        log.hours.append(HourTruth(h, True, np.ones(3), 1.0, 10.0, {}, np.ones(0), active))

    def alert(h: int, claims: str) -> Event:
        return Event(h, 1, h, "alert", {"claims": claims, "msg": "x"}, 0.0)

    alerts = [alert(2, "disturbance"), alert(4, "disturbance"), alert(6, "disturbance")]
    alerts += [alert(7, "disturbance"), alert(8, "limits")]
    assert false_and_band_alerts(log, alerts) == (2, 1)  # hours 2 and 7 are false


def test_agent_policy_of_ones_own_model_runs_without_the_search(tmp_path: Path) -> None:
    from gridresponder.policy.loaded import case_policy_path
    from gridresponder.sim.run import run_identity

    shipped = case_policy_path("wscc9")
    assert shipped is not None
    own = tmp_path / "run"  # a run folder, as `gridresponder train --out` writes it
    own.mkdir()
    (own / "model.zip").write_bytes(shipped.read_bytes())
    (own / "model.json").write_bytes(shipped.with_suffix(".json").read_bytes())
    cfg = RunConfig(case="wscc9", scenario="dos-battery1", day=TEST_DAYS[0], auto_apply=True,
                    policy="agent", model=str(own))  # fmt: skip
    scen = get_scenario("wscc9", "dos-battery1")
    # the policy is named by its bytes, wherever the file lies
    same = run_identity(
        RunConfig(case="wscc9", scenario="dos-battery1", auto_apply=True, policy="agent"), scen
    )
    assert run_identity(cfg, scen).config_sha256 == same.config_sha256
    store = EventStore.open(tmp_path / "s.sqlite")
    s = run_day(cfg, store).summary
    store.close()
    assert s.policy_used and set(s.policy_used) <= {"pretrained", "hold"}
    assert s.violations_with_engine <= s.violations_without_engine
    assert s.commands_to_unreachable <= 1


def test_the_day_is_scored_against_yardsticks_on_the_same_plant_day(dos_day) -> None:
    from gridresponder.sim.yardstick import with_yardstick, yardstick_days

    result, _ = dos_day
    s = result.summary
    case, scen = load_case("wscc9"), get_scenario("wscc9", "dos-battery1")
    # the env's noop episode on the run's plant day returns what the run's twin day scored
    (noop,) = yardstick_days(case, scen, [TEST_DAYS[0]], 0, "noop")
    assert noop.reward == pytest.approx(s.reward_without_engine, rel=1e-9)
    assert noop.violations == s.violations_without_engine
    # one env serves several days: an earlier day leaves nothing behind
    _, again = yardstick_days(case, scen, [TEST_DAYS[1], TEST_DAYS[0]], 0, "noop")
    assert again == noop
    (mpc,) = yardstick_days(case, scen, [TEST_DAYS[0]], 0, "mpc")
    assert mpc.reward > noop.reward
    out = with_yardstick(s.to_dict(), [mpc])
    want = (s.reward_with_engine - noop.reward) / (mpc.reward - noop.reward)
    assert out["score"] == pytest.approx(want)
    assert out["reward_mpc"] == mpc.reward and out["violations_mpc"] == mpc.violations
