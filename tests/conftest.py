import numpy as np
import pytest

from oomech.fom import fibres, zona
from oomech.fom.parameters import Parameters


@pytest.fixture(scope="session")
def params():
    return Parameters()


@pytest.fixture(scope="session")
def law(params):
    return zona.from_params(params.solver())


def random_states(n, seed=0, spread=0.15, s_low=0.97, N=32):
    """Random F with J comfortably above phi, random local frames and inclinations."""
    rng = np.random.default_rng(seed)
    F = np.eye(3) + spread * rng.standard_normal((n, 3, 3))
    F[np.linalg.det(F) < 0.4] = np.eye(3) * 1.05
    frame = np.linalg.qr(rng.standard_normal((n, 3, 3)))[0]
    fam = fibres.fibre_families(N)
    M = fibres.fibre_directions(rng.uniform(0.0, np.pi / 2, n), frame, fam)
    s = rng.uniform(s_low, 1.0, (n, fam.n))
    return F, M, fam, s
