import math

import pytest

from omr_rt import config as config_mod


@pytest.fixture
def paper_config():
    """Section 4.1 of the paper: the built-in defaults."""
    return config_mod.from_dict({}, "<paper>")


def close(a, b, tol=1e-9):
    return all(math.isclose(x, y, rel_tol=tol, abs_tol=tol) for x, y in zip(a, b))
