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


def complex_step(fun, F, h=1e-30):
    """dfun/dF (..., 3, 3) of a complex-safe scalar function by the complex step."""
    D = np.zeros(F.shape)
    for i in range(3):
        for j in range(3):
            Fc = F.astype(complex)
            Fc[..., i, j] += 1j * h
            D[..., i, j] = fun(Fc).imag / h
    return D


def fd_tangent(fun, F, eps=1e-7):
    """d fun/dF (..., 3, 3, 3, 3) of a tensor-valued function by central differences."""
    A = np.zeros(F.shape + (3, 3))
    for k in range(3):
        for l in range(3):
            Fp, Fm = F.copy(), F.copy()
            Fp[..., k, l] += eps
            Fm[..., k, l] -= eps
            A[..., k, l] = (fun(Fp) - fun(Fm)) / (2 * eps)
    return A


def rel(a, b):
    """Largest per-point relative error, scaled by each point's largest entry of b."""
    scale = np.abs(b).reshape(len(b), -1).max(axis=1)
    return (np.abs(a - b).reshape(len(b), -1).max(axis=1) / scale).max()
