"""The specimens' scatter about a mean curve carried to the estimate
(calibration.uncertainty.specimen_spread)."""
import types

import numpy as np
import pytest

from oomech.calibration import objective, targets, uncertainty


def _target(Fk, Vk, t, ti, labels):
    return targets.Target("compression", "relaxation", t, Fk.mean(axis=0), ti, Vk.mean(axis=0),
                          np.ones(ti.size), 140.0, 14.0, None, Fk, Vk, tuple(labels))


def test_for_a_linear_model_it_is_the_variance_of_the_per_specimen_estimates_over_n():
    """m(u) = u g(t): the mean curve's estimate is the mean of the specimens' own estimates,
    so the linearised jackknife is exact: var(u_k) / n."""
    rng = np.random.default_rng(3)
    t, ti = np.linspace(0.0, 10.0, 60), np.array([0.0, 2.0, 5.0, 9.0])
    g = 1.0 + np.sin(t)
    n = 7
    a = 20.0 * np.exp(0.1 * rng.standard_normal(n))
    Fk = a[:, None] * g + 0.3 * rng.standard_normal((n, t.size))
    Vk = 0.8 + 0.01 * rng.standard_normal((n, ti.size))           # the model's volume does not depend on u
    tg = _target(Fk, Vk, t, ti, [f"S{k}" for k in range(n)])
    obj = objective.Objective()
    blocks = obj.residual_blocks(tg, {"force": np.zeros(t.size), "volume_zp": tg.volume_zp})
    scale = -blocks["force"][0] / tg.force[0]                          # residual = scale (model - data)
    u_hat = float(g @ tg.force / (g @ g))
    u_k = Fk @ g / (g @ g)
    assert u_hat == pytest.approx(u_k.mean())
    J = np.concatenate([scale * g, np.zeros(ti.size)])[:, None]
    r = np.concatenate(list(obj.residual_blocks(tg, {"force": u_hat * g, "volume_zp": tg.volume_zp}).values()))
    s = uncertainty.specimen_spread(types.SimpleNamespace(residuals=r, jacobian=J), obj, [tg])
    assert s.n_specimens == n and s.t95 == pytest.approx(2.4469, abs=1e-4)
    assert s.sd_u[0] == pytest.approx(np.std(u_k, ddof=1) / np.sqrt(n), rel=1e-9)


def test_the_same_specimens_in_two_protocols_deviate_alike():
    """A stiff specimen is stiff in both files: matched by label, its two deviations add in
    one term (the spread of the two-protocol estimate), not as independent specimens."""
    rng = np.random.default_rng(5)
    t, ti = np.linspace(0.0, 10.0, 40), np.array([0.0, 5.0])
    g1, g2 = 1.0 + t / 10.0, 2.0 - t / 10.0
    n = 5
    a = 20.0 * np.exp(0.1 * rng.standard_normal(n))
    V = np.full((n, ti.size), 0.8)
    t1 = _target(a[:, None] * g1, V, t, ti, list("ABCDE"))
    t2 = _target(a[:, None] * g2, V, t, ti, list("ABCDE"))
    obj = objective.Objective()
    sc = [-obj.residual_blocks(tg, {"force": np.zeros(t.size), "volume_zp": tg.volume_zp})["force"][0] / tg.force[0]
          for tg in (t1, t2)]
    J = np.concatenate([sc[0] * g1, np.zeros(2), sc[1] * g2, np.zeros(2)])[:, None]
    s = uncertainty.specimen_spread(types.SimpleNamespace(residuals=np.zeros(J.shape[0]), jacobian=J), obj, [t1, t2])
    # every specimen is a(k) times both shapes: the joint estimate is exactly a(k), its spread sd(a)/sqrt(n)
    assert s.sd_u[0] == pytest.approx(np.std(a, ddof=1) / np.sqrt(n), rel=1e-9)


def test_one_curve_gives_no_specimen_spread():
    t, ti = np.linspace(0.0, 1.0, 5), np.array([0.0])
    tg = targets.Target("compression", "relaxation", t, t + 1.0, ti, np.ones(1), np.ones(1), 140.0, 14.0)
    fit = types.SimpleNamespace(residuals=np.zeros(6), jacobian=np.ones((6, 1)))
    assert uncertainty.specimen_spread(fit, objective.Objective(), [tg]) is None
