"""The whole generation procedure on a small grid, and its command."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from conftest import run_cli
from gridresponder.casegen.generate import GenerateConfig, Generated, generate_case
from gridresponder.cases import load_case
from gridresponder.cases.registry import case_from_spec
from gridresponder.cases.scenario_files import load_scenario_file
from gridresponder.cases.spec import parse_spec

run = run_cli


FAST = GenerateConfig(load_max=1.6, tune_days=2, check_days=1, max_rounds=1, n_reactors=2)


@pytest.fixture(scope="module")
def case14() -> Generated:
    return generate_case("case14", FAST)


def test_case14_is_placed_checked_and_reproducible(case14: Generated) -> None:
    a = case14
    b = generate_case("case14", FAST)
    assert a.spec == b.spec  # the same procedure, the same spec
    assert a.no_control.violations_per_day > 0  # a problem to solve
    # case14 without its synchronous condensers cannot hold the margin: the OPF falls back
    # to a narrower inset, and the spec says which band it held
    assert a.opf.converged and a.opf.inset_pu < FAST.margin_pu
    lo, hi = a.opf.band_pu
    assert lo == pytest.approx(FAST.vm_min_pu + a.opf.inset_pu)
    assert f"holding every bus within [{lo:.4f}, {hi:.4f}] pu" in a.spec.provenance
    assert a.spec.capacitors and a.spec.oltcs and a.spec.batteries
    last = a.rounds[-1]
    assert a.accepted == (last.greedy_violations_per_day <= FAST.accept_violations_per_day)
    assert f"Round {len(a.rounds)}:" in a.spec.provenance
    case = case_from_spec(a.spec)  # a valid case, devices where the spec says
    assert {c.bus for c in case.capacitors} == {c.bus for c in a.spec.capacitors}


def test_cli_writes_spec_and_scenarios(tmp_path: Path, case14: Generated) -> None:
    out = tmp_path / "c14.toml"
    res = run("cases", "generate", "--net", "case14", "--out", str(out), "--load-max", "1.6",
              "--tune-days", "2", "--check-days", "1", "--max-rounds", "1", "--n-reactors", "2",
              "--scenarios-out", str(tmp_path / "scen"), "--json")  # fmt: skip
    assert res.returncode in (0, 1), res.stderr
    summary = json.loads(res.stdout)
    spec = parse_spec(tomllib.loads(out.read_text()), "c14")
    assert len(spec.capacitors) == summary["capacitors"] + summary["reactors"]
    # case14's light-load OPF leaves no bus above the band, with no control (step 3b) or
    # under the greedy search on the tune days (step 3c)
    assert summary["reactors"] == 0 and summary["kept_round"] == 1
    assert len(summary["rounds"]) == 1 and summary["rounds"][0]["n_capacitors"] > 0
    assert case14.spec == spec  # the options are FAST's settings
    files = sorted((tmp_path / "scen").glob("*.toml"))
    assert files and all(load_scenario_file(f).events for f in files)
    assert (res.returncode == 0) == summary["accepted"]


def test_cli_bad_input_is_one_line_exit_2(tmp_path: Path) -> None:
    res = run("cases", "generate", "--net", "nosuchcase", "--out", str(tmp_path / "x.toml"))
    assert res.returncode == 2
    assert "nosuchcase" in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.toml").exists()


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "net", "load_max"),
    [("case118", "case118", 1.3), ("illinois200", "case_illinois200", 1.5)],
)
def test_shipped_spec_is_the_procedure_s_output(name: str, net: str, load_max: float) -> None:
    g = generate_case(net, GenerateConfig(name=name, load_max=load_max))
    assert g.accepted
    assert g.spec == load_case(name).spec  # the shipped file is what the procedure writes


@pytest.mark.parametrize(("net", "opf_runs"), [("case14", 1), ("case30", 2)])
def test_later_rounds_keep_an_opf_that_could_not_hold_the_margin(
    monkeypatch, net: str, opf_runs: int
) -> None:
    # case14 cannot hold the first round's margin (its OPF falls back), case30 can: only
    # case30's second round, with its wider margin, runs the OPF again
    from gridresponder.casegen import generate as gen
    from gridresponder.casegen import placement as pl

    margins: list[float] = []
    real = pl.opf_setpoints

    def counted(spec, margin_pu):
        margins.append(margin_pu)
        return real(spec, margin_pu)

    monkeypatch.setattr(pl, "opf_setpoints", counted)
    monkeypatch.setattr(gen, "_greedy_check", lambda spec, days: (1.0, 5.0))  # never accepted
    cfg = GenerateConfig(load_max=1.6, tune_days=1, check_days=1, max_rounds=2)
    g = generate_case(net, cfg)
    assert len(g.rounds) == 2 and not g.accepted
    assert margins == [0.01, 0.015][:opf_runs]
    assert ("(round 1's, kept)" in g.spec.provenance) == (opf_runs == 1)
    assert dict(g.spec.vm_setpoints) == dict(g.opf.vm_setpoints)


def test_reactors_go_through_the_whole_procedure(monkeypatch) -> None:
    # case14 with every generator at 1.065 pu (the OPF's set-points raised): the light hours
    # take its load buses above the band, and step 3b places reactors there
    from dataclasses import replace

    from gridresponder.casegen import placement as pl

    real = pl.opf_setpoints

    def raised(spec, margin_pu):
        opf = real(spec, margin_pu)
        return replace(opf, vm_setpoints=tuple((b, 1.065) for b, _ in opf.vm_setpoints))

    monkeypatch.setattr(pl, "opf_setpoints", raised)
    cfg = GenerateConfig(load_min=0.4, load_max=0.8, tune_days=1, check_days=1, max_rounds=1,
                         n_reactors=2)  # fmt: skip
    g = generate_case("case14", cfg)
    reactors = [c for c in g.spec.capacitors if c.q_mvar < 0]
    assert reactors and g.rounds[0].n_reactors == len(reactors) <= 2
    assert all(c.name == f"Reactor {c.bus}" for c in reactors)
    n_caps = len(g.spec.capacitors) - len(reactors)
    noun = "reactor" if len(reactors) == 1 else "reactors"
    assert f"with {n_caps} capacitors, {len(reactors)} {noun}," in g.spec.description
    assert f"Round 1: {n_caps} capacitors, {len(reactors)} {noun}, margin" in g.spec.provenance
    assert "highest voltage off the generators at day" in g.spec.provenance
    case = case_from_spec(g.spec)  # a valid case: the reactors absorb (pandapower: q > 0)
    absorbing = case.net.shunt.q_mvar[[c.shunt_index for c in case.capacitors if c.q_mvar < 0]]
    assert (absorbing > 0).all()


def test_without_a_passing_round_the_round_with_the_fewest_violations_is_kept(monkeypatch) -> None:
    from dataclasses import replace

    from gridresponder.casegen import generate as gen

    checked = []
    results = iter([(4.0, 9.0), (1.0, 9.0), (2.0, 9.0)])  # round 2 the best, none passing

    def check(spec, days):
        checked.append(spec)
        return next(results)

    monkeypatch.setattr(gen, "_greedy_check", check)
    cfg = GenerateConfig(load_max=1.6, tune_days=1, check_days=1, max_rounds=3)
    g = generate_case("case14", cfg)
    assert [r.greedy_violations_per_day for r in g.rounds] == [4.0, 1.0, 2.0]
    assert not g.accepted
    assert checked[1] != checked[2]  # each round placed anew: keeping the last would show
    assert replace(g.spec, description="", provenance="") == checked[1]
    assert g.kept == 1 and dict(g.spec.vm_setpoints) == dict(g.opf.vm_setpoints)
    assert "Kept: round 2's devices, the fewest greedy violations." in g.spec.provenance
    assert "NOT accepted" in g.spec.provenance


def test_of_equal_rounds_the_later_is_kept_and_needs_no_kept_line(monkeypatch) -> None:
    from gridresponder.casegen import generate as gen

    results = iter([(3.0, 9.0), (1.0, 9.0), (1.0, 9.0)])
    monkeypatch.setattr(gen, "_greedy_check", lambda spec, days: next(results))
    g = generate_case("case14", GenerateConfig(load_max=1.6, tune_days=1, check_days=1,
                                               max_rounds=3))  # fmt: skip
    assert g.kept == 2 and "Kept:" not in g.spec.provenance


def test_step_3c_reactors_reach_the_spec_and_its_evidence(monkeypatch) -> None:
    from gridresponder.casegen import generate as gen
    from gridresponder.casegen.residual import ResidualReactors
    from gridresponder.cases.spec import CapacitorSpec

    r = CapacitorSpec("Reactor 13", 13, -5.0)
    monkeypatch.setattr(gen, "residual_reactors",
                        lambda *a, **k: ResidualReactors((r,), 0.0123, (0, 3)))  # fmt: skip
    g = generate_case("case14", replace_cfg(FAST, n_reactors=1))
    assert r in g.spec.capacitors and g.rounds[0].n_reactors == 1
    assert g.rounds[0].step3c.reactors == (r,)
    assert "1 reactor," in g.spec.description
    assert ("1 by step 3c: the greedy search on the tune days left up to 0.01230 pu above the "
            "band, at day 0 hour 3") in g.spec.provenance  # fmt: skip
    assert "highest voltage off the generators" not in g.spec.provenance  # no 3b reactor


def replace_cfg(cfg: GenerateConfig, **kw: object) -> GenerateConfig:
    from dataclasses import replace

    return replace(cfg, **kw)  # type: ignore[arg-type]
