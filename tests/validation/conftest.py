import numpy as np
import pytest

import jflex


@pytest.fixture(scope="session")
def reference():
    """Load a shipped reference CSV (shared/reference, copied into jflex/examples/reference)."""
    folder = jflex.examples.reference_dir()
    assert folder is not None, "reference data not found"

    def load(name):
        data = np.genfromtxt(folder / name, delimiter=",", names=True)
        return {k: np.asarray(data[k]) for k in data.dtype.names}

    return load
