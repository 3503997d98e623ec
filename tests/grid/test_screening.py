import pytest

from gridresponder.cases import load_case
from gridresponder.errors import InputError
from gridresponder.grid import PowerFlow
from gridresponder.grid.screening import base_setpoints, outage_elements, parse_contingency, screen


def test_n1_and_n2_counts_and_order():
    case = load_case("ieee24")
    n = len(outage_elements(case))
    assert n == 38 + 10  # 33 lines + 5 transformers + 10 in-service generators
    n1 = screen(case, order=1)
    assert len(n1) == n
    n2 = screen(case, order=2)
    assert len(n2) == n + n * (n - 1) // 2
    keys = [r.sort_key() for r in n1]
    assert keys == sorted(keys)
    # non-converged (islanding) outages rank first
    first_converged = next(k for k, r in enumerate(n1) if r.converged)
    assert all(not r.converged for r in n1[:first_converged])


def test_screen_agrees_with_single_solves():
    case = load_case("ieee24")
    results = {r.id: r for r in screen(case, order=1)}
    uc1 = results["OLTC 24-3"]
    (el,) = parse_contingency(case, "oltc 24-3")
    r = PowerFlow(case).solve(
        base_setpoints(case, 1.0).with_(outages=frozenset({(el.element, el.index)}))
    )
    assert uc1.vm_min_pu == pytest.approx(float(r.vm_pu.min()))
    assert uc1.violated_buses == int(((r.vm_pu < 0.95 - 1e-6) | (r.vm_pu > 1.05 + 1e-6)).sum())


def test_parse_contingency_errors():
    case = load_case("wscc9")
    assert [e.id for e in parse_contingency(case, "Line 6-7+OLTC 1-4")] == ["Line 6-7", "OLTC 1-4"]
    with pytest.raises(InputError, match="unknown contingency 'Line 1-2'"):
        parse_contingency(case, "Line 1-2")
    with pytest.raises(InputError, match="order must be 1 or 2"):
        screen(case, order=3)
    with pytest.raises(InputError, match="load scale must be > 0"):
        base_setpoints(case, 0.0)
