import warnings

import numpy as np
import pytest
from hypothesis import settings

from so3control.exceptions import InputWarning

# numba compiles on first call: no per-example deadline
settings.register_profile("so3control", deadline=None, max_examples=100)
settings.load_profile("so3control")

J_PAPER = np.diag([0.1, 0.1, 0.15])
RD_PRINTED = np.array([[1.0, 0.0, 0.5], [0.0, 0.707, 0.5], [0.0, -0.5, 0.707]])  # (35)


@pytest.fixture
def quiet():
    """Silence the package's own input warnings (the printed preset's k_c, (35)'s projection)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InputWarning)
        yield


@pytest.fixture
def allow_code():
    """``so3control.allow_code`` for one test (its ``--allow-code``): the roots are forgotten after it."""
    from so3control import _trust

    before = _trust.allowed_roots()
    yield _trust.allow_code
    _trust.reset_allowed()
    _trust.allow_code(*before)
