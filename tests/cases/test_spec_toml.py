"""A case spec written as TOML reads back equal."""

from __future__ import annotations

import tomllib

import pytest

from gridresponder.cases import load_case
from gridresponder.cases.spec import parse_spec
from gridresponder.cases.spec_toml import spec_to_toml
from gridresponder.errors import InputError


@pytest.mark.parametrize("name", ["case118", "illinois200"])
def test_round_trip(name: str) -> None:
    spec = load_case(name).spec
    text = spec_to_toml(spec)
    assert parse_spec(tomllib.loads(text), "written") == spec


def test_a_rid_table_is_refused() -> None:
    with pytest.raises(InputError, match=r"\[rid\]"):
        spec_to_toml(load_case("wscc9").spec)
