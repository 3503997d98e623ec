import warnings

import numpy as np
import pytest

warnings.filterwarnings("ignore", message=".*numba.*")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)
