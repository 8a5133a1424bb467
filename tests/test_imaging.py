"""Torus cubature (Eq. 1) on pixel phantoms converges to the exact volumes."""
import numpy as np

from oomech.datasets import imaging


def circle(R, n=600, zc=0.0):
    a = np.linspace(-np.pi / 2, np.pi / 2, n)
    return np.stack([R * np.cos(a), zc + R * np.sin(a)])


def mean_error(fun, exact, h, trials=4, seed=0):
    rng = np.random.default_rng(seed)
    errs = [abs(fun(h, tuple(rng.uniform(0, h, 2))) / exact - 1) for _ in range(trials)]
    return float(np.mean(errs))


def test_sphere_and_shell_converge():
    R, Ri = 71.355, 56.925
    sphere = lambda h, o: imaging.region_volume(circle(R), h, o)                       # noqa: E731
    shell = lambda h, o: imaging.region_volume(circle(R), h, o, hole=circle(Ri))       # noqa: E731
    for fun, exact in ((sphere, 4 / 3 * np.pi * R**3), (shell, 4 / 3 * np.pi * (R**3 - Ri**3))):
        hs = np.array([4.0, 2.0, 1.0, 0.5])
        e = np.array([mean_error(fun, exact, h) for h in hs])
        rate = np.polyfit(np.log(hs), np.log(e), 1)[0]
        assert e[-1] < 2e-3
        assert rate > 1.2, (rate, e)        # boundary pixels: O(h^1.5) on average (lattice counting)


def test_cubature_is_exact_for_the_pixel_set():
    # a region made exactly of pixels: 2 x 3 pixels right of the axis (and mirror)
    h = 1.0
    outline = np.array([[0, 2, 2, 0], [0, 0, 3, 3]], dtype=float)
    radii = imaging.rasterise(outline, h)
    assert len(radii) == 12
    # exact volume of the revolved rectangle: pi r^2 height = pi 4 3
    assert np.isclose(imaging.torus_volume(radii, h), np.pi * 4 * 3)
