"""The CLI: JSON contracts, and bad input as one line with exit code 2."""

import json
import subprocess
import sys

import pytest


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gridresponder.cli.main", *args],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def test_powerflow_json_contract():
    p = run("powerflow", "--case", "ieee24", "--contingency", "OLTC 24-3", "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert set(d) == {"converged", "buses", "branches", "losses_mw", "load_mw"}
    assert d["converged"] and len(d["buses"]) == 24 and len(d["branches"]) == 38
    trafo = next(b for b in d["branches"] if b["name"] == "OLTC 24-3")
    assert trafo["i_ka"] == 0.0


def test_contingencies_json():
    p = run("contingencies", "--case", "wscc9", "--order", "2", "--top", "3", "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["n_screened"] == 10 + 45 and len(d["top"]) == 3


def test_profile_shows_violations():
    d = json.loads(run("profile", "--case", "wscc9", "--json").stdout)
    assert d["violating_hours"] >= 6 and len(d["hours"]) == 24


def test_cases_show_and_export(tmp_path):
    d = json.loads(run("cases", "show", "wscc9", "--json").stdout)
    assert [c["bus"] for c in d["capacitors"]] == [7, 9]
    out = tmp_path / "w.json"
    assert run("cases", "export", "ieee24", "--out", str(out)).returncode == 0
    import pandapower as pp

    assert len(pp.from_json(str(out)).shunt) == 11


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("powerflow", "--case", "nope"), "unknown case 'nope'"),
        (("powerflow", "--case", "wscc9", "--contingency", "Line 1-2"), "unknown contingency"),
        (("contingencies", "--order", "3"), "order must be 1 or 2"),
        (("profile", "--day", "400"), "day must be in 0..363"),
        (("powerflow", "--load-scale", "abc"), "valid number"),
    ],
)
def test_bad_input_is_one_line_exit_2(args, message):
    p = run(*args)
    assert p.returncode == 2
    assert message in p.stderr
    assert "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_malformed_spec_file(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(
        'name = "s"\nbase = "case9"\n[[capacitor]]\nname = "C"\nbus = 42\nq_mvar = 1.0\n'
    )
    p = run("cases", "show", str(spec))
    assert p.returncode == 2 and "C: bus 42 does not exist" in p.stderr
