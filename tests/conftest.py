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


TOY_SPEC = """
[campaign]
name = "toy"
samples = {samples}
sampler = "sobol"
seed = 3
mesh = "coarse"
cases = ["compression"]
protocols = ["relaxation", "cyclic"]
split = [0.7, 0.15, 0.15]
output_rate = 0.2
min_points = 20
hold_points = 30

[vary.c0]
low = 1.0e4
high = 4.0e4
scale = "log"

[vary.k_ref]
low = 3.0e-13
high = 1.2e-12
scale = "log"

[vary.D]
low = {D_low}
high = 150.0
"""


def toy_response(ps_kind, t, delta, c0, k_ref, D):
    """An analytic stand-in for the FOM: Hertz-like loading, relaxation with a
    permeability-controlled time, ZP volume loss with the same time. ``delta`` is a
    callable delta(t); the hereditary integral is evaluated on a fixed fine grid, so the
    response does not depend on the output times asked for."""
    A = 60.0 * (c0 / 2e4) ** 0.8 * (D / 140.0) ** 1.5
    tau = 8.0 * np.sqrt(6e-13 / k_ref)
    tf = np.union1d(np.linspace(0.0, float(np.max(t)), 20001), t)
    g = delta(tf) ** 1.5
    memory = np.zeros_like(tf)
    for i in range(1, tf.size):                    # exact for g linear within each fine interval
        h = tf[i] - tf[i - 1]
        e = np.exp(-h / tau)
        memory[i] = memory[i - 1] * e + A * (g[i] - g[i - 1]) * (tau / h) * (1 - e)
    F = np.interp(t, tf, 0.55 * A * g + 0.45 * memory)
    d = delta(t)
    vzp = 1.0 - 0.35 * d + 0.1 * d * np.exp(-t / (3 * tau))
    vop = 1.0 - 2e-3 * d ** 2
    return F, vzp, vop


TOY_TRUTH = {"c0": 2.3e4, "k_ref": 5e-13}


def toy_target(D=141.0, noise=0.2, seed=1, truth=TOY_TRUTH, dt=0.1):
    """A compression-relaxation measurement of the toy response: force every ``dt`` s with
    Gaussian noise, ZP volume at six image times with 0.002 noise."""
    from oomech.calibration import targets as T
    from oomech.fom import protocol

    prot = protocol.relaxation(D)
    t = np.arange(0, prot.duration, dt)
    F, _, _ = toy_response("relaxation", t, prot, truth["c0"], truth["k_ref"], D)
    tr = prot.times[1]
    ti = np.array([0.0, tr / 3, 2 * tr / 3, tr, tr + 150, tr + 300])
    _, vz, vo = toy_response("relaxation", ti, prot, truth["c0"], truth["k_ref"], D)
    rng = np.random.default_rng(seed)
    return T.Target("compression", "relaxation", t, F + rng.normal(0, noise, t.size), ti,
                    vz + rng.normal(0, 0.002, ti.size), vo, D, 14.4)


def make_toy_campaign(out, samples=48, D_low=130.0, spec_text=None):
    """A campaign in the real schema, with curves from :func:`toy_response` (no FOM);
    ``spec_text``: another spec of the toy's cases, protocols and varied quantities."""
    import xarray as xr

    from oomech import io
    from oomech.datasets import campaign, grid, spec as spec_mod

    out.mkdir(parents=True, exist_ok=True)
    (out / "spec.toml").write_text(spec_text or TOY_SPEC.format(samples=samples, D_low=D_low))
    spec = spec_mod.load(out / "spec.toml")
    for task in campaign.tasks(spec):
        v = dict(task.values)
        ps = spec.protocols[task.protocol]
        prot = ps.build(v["D"])
        t = grid.times(prot, spec.grid_nodes(ps))
        d = prot(t)
        F, vzp, vop = toy_response(ps.kind, t, prot, v["c0"], v["k_ref"], v["D"])
        part = xr.Dataset({"delta": ("time", d, {"units": "1"}), "force": ("time", F, {"units": "uN"}),
                           "volume_zp": ("time", vzp, {"units": "1"}), "volume_op": ("time", vop, {"units": "1"})},
                          coords={"time": ("time", t, {"units": "s"})},
                          attrs={"sample": task.sample, "case": task.case, "protocol": ps.label, "status": "ok",
                                 "reason": "", "wall_time_s": 0.0, "newton_iterations_per_step": 0.0})
        io.write_netcdf(part, out / "parts" / f"{task.key(spec)}.nc")
    return campaign.assemble(spec, out)


@pytest.fixture(scope="session")
def toy_campaign(tmp_path_factory):
    return make_toy_campaign(tmp_path_factory.mktemp("toy"))
