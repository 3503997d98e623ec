"""Family evaluation: day i paired with generated scenario i, scores, and the CLI's edges."""

import json

import pytest

from gridresponder.agents.baselines import NoOpPolicy, RulePolicy
from gridresponder.agents.evaluate import (
    PERTURBED_LOAD,
    eval_families,
    evaluate_family,
    evaluate_policies,
    run_day,
    with_scores,
)
from gridresponder.cases import load_case
from gridresponder.cases.calendar import VALIDATION_DAYS
from gridresponder.cli import main as cli
from gridresponder.env.families import generate
from gridresponder.env.voltvar import VoltVarEnv
from gridresponder.errors import InputError

DAYS = [VALIDATION_DAYS[0], VALIDATION_DAYS[-1]]


def test_score_is_reward_normalised_between_noop_and_mpc():
    pols = {
        "noop": {"mean_reward": -0.5},
        "mpc": {"mean_reward": -0.1},
        "agent": {"mean_reward": -0.2},
    }
    out = with_scores(pols)
    assert out["noop"]["score"] == 0.0 and out["mpc"]["score"] == 1.0
    assert out["agent"]["score"] == pytest.approx(0.75)  # (-0.2 + 0.5) / (-0.1 + 0.5)
    assert with_scores({"agent": {"mean_reward": -0.2}})["agent"]["score"] is None
    # mpc no better than noop (or by a hair): no score rather than flipped or inflated ones
    for r_mpc in (-0.6, -0.5, -0.5 + 1e-5):
        out = with_scores({"noop": {"mean_reward": -0.5}, "mpc": {"mean_reward": r_mpc},
                           "agent": {"mean_reward": -0.2}})  # fmt: skip
        assert out["agent"]["score"] is None, r_mpc


def test_family_days_are_paired_with_the_family_scenarios_in_order():
    res = evaluate_family("wscc9", "dos", {"noop": NoOpPolicy()}, DAYS, seed=3)
    scens = generate(load_case("wscc9"), "dos", len(DAYS), 3, split="eval")
    env = VoltVarEnv("wscc9", scens[0], comms="dos")
    by_hand = [run_day(env, NoOpPolicy(), d, 3 + i, scens[i]) for i, d in enumerate(DAYS)]
    got = res["policies"]["noop"]
    for key in ("mean_reward", "violations", "switches"):
        assert got[key] == pytest.approx(sum(r[key] for r in by_hand) / len(DAYS))
    assert res["scenario"] == "dos" and res["days"] == DAYS


def test_perturbed_load_family_changes_the_days_loads():
    pols = {"noop": NoOpPolicy(), "rule": RulePolicy()}
    plain = evaluate_family("wscc9", "normal", pols, DAYS, seed=0)["policies"]
    pert = evaluate_family("wscc9", PERTURBED_LOAD, pols, DAYS, seed=0)["policies"]
    assert abs(pert["noop"]["mean_reward"] - plain["noop"]["mean_reward"]) > 1e-3
    assert PERTURBED_LOAD in eval_families("wscc9") and "held-out" in eval_families("ieee24")


def test_bad_family_inputs_are_one_line_errors():
    with pytest.raises(InputError, match="unknown family"):
        evaluate_family("wscc9", "no-such", {"noop": NoOpPolicy()}, DAYS)
    with pytest.raises(InputError, match="one per day"):
        evaluate_policies("wscc9", ["normal"], ["noop"], DAYS)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--scenario", "normal", "--family", "dos"], "exclusive"),
        (["--family", "no-such"], "unknown family"),
        (["--days-split", "train"], "days-split"),
        (["--policies", "search"], "unknown yardstick"),
        (["--family", "dos", "--feedback", "x.sqlite"], "feedback"),
    ],
)
def test_cli_evaluate_rejects_bad_flags_with_exit_2(tmp_path, monkeypatch, capsys, args, message):
    if "--feedback" in args:
        (tmp_path / "x.sqlite").write_bytes(b"")
        args = [a if a != "x.sqlite" else str(tmp_path / "x.sqlite") for a in args]
    argv = ["gridresponder", "evaluate", "--case", "wscc9", "--model", "none", *args]
    monkeypatch.setattr("sys.argv", argv)
    with pytest.raises(SystemExit) as exc:
        cli.main()
    err = capsys.readouterr().err
    assert exc.value.code == 2, err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_cli_evaluate_family_json_shape(monkeypatch, capsys):
    argv = ["gridresponder", "evaluate", "--case", "wscc9", "--model", "none", "--family",
            "load-loss", "--days-split", "validation", "--days", "1", "--policies", "noop,rule",
            "--json"]  # fmt: skip
    monkeypatch.setattr("sys.argv", argv)
    cli.main()
    out = json.loads(capsys.readouterr().out)
    assert set(out["families"]) == {"load-loss"} and out["split"] == "validation"
    assert set(out["families"]["load-loss"]["policies"]) == {"noop", "rule"}
