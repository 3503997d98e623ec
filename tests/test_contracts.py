"""The import-linter contracts hold, and fail when the control centre reaches for the truth."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT = Path(sys.executable).with_name("lint-imports")


def _lint(root: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(root / "src")}
    return subprocess.run(
        [str(LINT), "--config", str(root / "pyproject.toml"), "--no-cache"],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


@pytest.fixture(scope="module")
def tree(tmp_path_factory: pytest.TempPathFactory) -> Path:
    dst = tmp_path_factory.mktemp("contracts")
    shutil.copytree(ROOT / "src", dst / "src", ignore=shutil.ignore_patterns("*.egg-info"))
    shutil.copy(ROOT / "pyproject.toml", dst / "pyproject.toml")
    return dst


@pytest.mark.parametrize(
    ("module", "forbidden"),
    [
        ("respond/engine.py", "gridresponder.plant"),
        ("respond/plan.py", "gridresponder.env.voltvar"),
        ("hmi/views.py", "gridresponder.cases.scenarios"),
    ],
)
def test_control_centre_contract_fails_when_broken(tree: Path, module: str, forbidden: str) -> None:
    path = tree / "src" / "gridresponder" / module
    original = path.read_text()
    try:
        path.write_text(original + f"\nimport {forbidden}  # noqa: E402, F401\n")
        out = _lint(tree)
    finally:
        path.write_text(original)
    assert out.returncode != 0
    assert "The control centre knows only what arrived over the wire" in out.stdout
    assert "BROKEN" in out.stdout


def test_indirect_import_is_caught(tree: Path) -> None:
    """respond → rid.case_rid → cases.scenarios is a chain the contract must see."""
    path = tree / "src" / "gridresponder" / "respond" / "plan.py"
    original = path.read_text()
    try:
        path.write_text(original + "\nimport gridresponder.rid.case_rid  # noqa: E402, F401\n")
        out = _lint(tree)
    finally:
        path.write_text(original)
    assert out.returncode != 0
    assert "gridresponder.cases.scenarios" in out.stdout
