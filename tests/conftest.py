import subprocess
import sys
import warnings

import numpy as np
import pytest

warnings.filterwarnings("ignore", message=".*numba.*")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    """``gridresponder ARGS`` in a fresh interpreter: its exit code, stdout and stderr."""
    return subprocess.run(
        [sys.executable, "-m", "gridresponder.cli.main", *args],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
