"""Intrusive POD-Galerkin reduced model of the FOM's nonlinear residual, with ECSW.

The unknowns are x = V a with a block-diagonal basis V = diag(V_u, V_mu, V_p) (POD of
the field snapshots, per field). The reduced equations are the Galerkin projection of
the FOM's residual with the same time stepping, Newton's method with line search,
contact law and internal variables (:mod:`oomech.fom.problem` evaluates them; nothing of
the physics is re-implemented here):

    r_red(a) = V_f^T R(V a) + kappa V_c^T V_c a = 0,   K_red = V_f^T K V + kappa V_c^T V_c,

where V_f is V with the rows of the dofs constrained in that step set to zero (the
mu = 0 condition on the drained free surface changes with contact) and the last term is
a penalty holding those dofs at zero (``kappa`` relative to the mu block of the
Jacobian). The reduced Jacobian is the exact derivative of r_red, so Newton converges
quadratically.

Pressure stability of the mixed OP: the u basis is enriched with the supremizers of the
p modes, s_i = A^{-1} B^T psi_i (A the u block and B the p-u block of the FOM Jacobian in
the reference state), which makes the reduced inf-sup constant equal to the FOM's on
the pressure subspace (:func:`inf_sup`, tested).

Hyper-reduction (ECSW, energy-conserving sampling and weighting): the reduced residual is
a sum of element contributions, r_red = sum_e V_e^T r_e. On training trajectories of the
plain Galerkin model, a sparse non-negative weight vector xi solves
min ||G xi - G 1|| to a tolerance (greedy NNLS, :func:`sparse_nnls`); online only the
sampled ZP and OP elements are integrated, with weights xi (``Spaces.sampled``), and
their internal variables are the only ones carried. With ``unit="point"`` the columns of
G are single quadrature points instead of elements (``Spaces.pointwise``: every point a
one-point element, the same discrete problem): the empirical quadrature of EQP with
ECSW's non-negative weights, a finer choice that leaves fewer constitutive updates. The contact surface (a few facets,
O(sqrt n)) is integrated in full, so the reaction force is exact for the reduced state;
volumes are evaluated from the reconstructed field.
"""
from __future__ import annotations

import dataclasses
import logging
import time as _time

import numpy as np
import scipy.sparse.linalg as spla
from scipy.optimize import nnls

from oomech import tolerances
from oomech.datasets.spec import ProtocolSpec
from oomech.errors import InputError
from oomech.fom import enclosed, problem, solver, solver_table, spaces
from oomech.fom import mesh as mesh_mod
from oomech.fom import protocol as protocol_mod
from oomech.fom.parameters import Parameters
from oomech.fom.problem import State
from oomech.fom.simulate import DEFAULT_PENALTY, obstacles, time_integration_attrs, trajectory_dataset
from oomech.fom.spaces import SAMPLING_UNITS
from oomech.rom.pod import pod

log = logging.getLogger(__name__)

FIELDS = ("u", "mu", "p")
#: penalty on the constrained (drained) mu dofs, relative to max |diag K_mu,mu|
KAPPA_REL = 1.0e2


def _checked_unit(unit: str) -> str:
    if unit not in SAMPLING_UNITS:
        raise InputError("sampling", f"allowed values are {list(SAMPLING_UNITS)}, got {unit!r}")
    return unit


@dataclasses.dataclass(frozen=True)
class GalerkinROM:
    case: str
    level: str
    protocol: dict                 # the training protocol (kind, options)
    V: np.ndarray                  # (n_dofs, k) block-diagonal basis
    blocks: dict                   # field -> (first, last) column range; u includes supremizers
    n_supremizers: int
    box: object                    # surrogate.curves.InputBox of the training parameters
    zp_rows: np.ndarray | None = None     # ECSW sample (None: every element, weight 1)
    zp_weights: np.ndarray | None = None
    op_rows: np.ndarray | None = None
    op_weights: np.ndarray | None = None
    #: what the rows of the sample index: "element" rows, or quadrature "point"s (e * nq + q)
    sampling: str = "element"
    meta: dict = dataclasses.field(default_factory=dict)

    @property
    def k(self) -> int:
        return self.V.shape[1]

    @property
    def hyper_reduced(self) -> bool:
        return self.zp_rows is not None

    def with_sampling(self, zp_rows, zp_weights, op_rows, op_weights, sampling="element", **meta) -> "GalerkinROM":
        _checked_unit(sampling)
        return dataclasses.replace(self, zp_rows=np.asarray(zp_rows, int), zp_weights=np.asarray(zp_weights, float),
                                   op_rows=np.asarray(op_rows, int), op_weights=np.asarray(op_weights, float),
                                   sampling=sampling, meta=self.meta | meta)

    def without_sampling(self) -> "GalerkinROM":
        return dataclasses.replace(self, zp_rows=None, zp_weights=None, op_rows=None, op_weights=None,
                                   sampling="element")

    def truncated(self, k_u: int, k_mu: int, k_p: int) -> "GalerkinROM":
        """A copy with the first modes of each field only (supremizers of the kept p modes
        are kept; the ECSW sample is dropped: it was trained for the full basis)."""
        cols = []
        s, e = self.blocks["u"]
        n_pod_u = e - s - self.n_supremizers
        cols += list(range(s, s + min(k_u, n_pod_u)))
        n_sup = min(k_p, self.n_supremizers)
        cols += list(range(s + n_pod_u, s + n_pod_u + n_sup))
        blocks = {"u": (0, len(cols))}
        for f, k in (("mu", k_mu), ("p", k_p)):
            s, e = self.blocks[f]
            a = len(cols)
            cols += list(range(s, s + min(k, e - s)))
            blocks[f] = (a, len(cols))
        return dataclasses.replace(self.without_sampling(), V=self.V[:, cols], blocks=blocks, n_supremizers=n_sup)

    def reconstruct(self, a) -> np.ndarray:
        return np.asarray(a) @ self.V.T


# ---------------------------------------------------------------------------- reductor
def _orthonormalise(W, against=None):
    """Columns of W made orthonormal (and orthogonal to ``against``), dependent ones dropped."""
    if against is not None and against.size:
        for _ in range(2):
            W = W - against @ (against.T @ W)
    Q, R = np.linalg.qr(W)
    keep = np.abs(np.diag(R)) > 1e-10 * max(np.abs(np.diag(R)).max(initial=0.0), 1e-300)
    return Q[:, keep]


def reference_blocks(case, level, params=None, geometry=None):
    """A (u free x u free) and B (p x u free) of the FOM Jacobian in the reference state,
    with the free u dofs: the operators of the supremizers and the inf-sup check."""
    cm = mesh_mod.build(case, geometry, level)
    S = spaces.build_spaces(cm)
    P = problem.CellProblem(S, Parameters(params or {}), DEFAULT_PENALTY, lambda t: obstacles(case, cm.geometry)(0.0))
    st = P.initial_state()
    ev = P.evaluate(st.x, st, 1.0)
    pat = P.scatter.reduced(np.ones(S.n_dofs, dtype=bool))
    K = pat.matrix(ev.coo).tocsr()
    free = P.free_mask(st)
    uf = np.nonzero(free[: S.n_u])[0]
    pp = np.arange(S.p_offset, S.n_dofs)
    return K[uf][:, uf].tocsc(), K[pp][:, uf].tocsr(), uf, S


def supremizers(Vp, A, B, uf, n_u):
    """s_i = A^{-1} B^T psi_i for the p modes psi_i (columns of Vp, p dofs only)."""
    lu = spla.splu(A)
    rhs = B.T @ Vp
    Sf = np.column_stack([lu.solve(rhs[:, i]) for i in range(rhs.shape[1])]) if rhs.shape[1] else np.zeros((uf.size, 0))
    out = np.zeros((n_u, Sf.shape[1]))
    out[uf] = Sf
    return out


def inf_sup(Vu, Vp, A, B, uf):
    """Reduced inf-sup constant min_q max_v q^T B v / (|q| |v|_A) over the reduced spaces
    (Euclidean norm on p coefficients), and the FOM's on the same pressure space."""
    Vuf = Vu[uf]
    Ar = Vuf.T @ (A @ Vuf)
    Br = Vp.T @ (B @ Vuf)
    lam_r = np.linalg.eigvalsh(Br @ np.linalg.solve(Ar, Br.T))
    lu = spla.splu(A)
    BtV = B.T @ Vp
    X = np.column_stack([lu.solve(BtV[:, i]) for i in range(BtV.shape[1])])
    lam_h = np.linalg.eigvalsh(BtV.T @ X)
    return float(np.sqrt(max(lam_r.min(), 0.0))), float(np.sqrt(max(lam_h.min(), 0.0)))


def reduce(snap, level=None, energy=1.0 - 1e-6, max_modes=(40, 20, 10), with_supremizers=True) -> GalerkinROM:
    """The reductor: POD bases of the training snapshots (``rom.regression.Snapshots``,
    not modified) and the supremizer enrichment -> a plain (not hyper-reduced) ROM.
    ``level``: the snapshots' mesh level (default: the one their campaign records). The
    ROM integrates with the solver table of the snapshots' campaign (``meta["fom_solver"]``),
    so it reproduces the same time discretisation."""
    level = level or snap.protocol.get("mesh", "coarse")

    tr = snap.where("train")
    if tr.X.shape[0] < 2:
        raise InputError("dataset", "the POD-Galerkin ROM needs at least 2 training samples with fields")
    modes = {}
    info = {}
    for f, kmax in zip(FIELDS, max_modes):
        S = tr.field(f).reshape(-1, tr.field(f).shape[-1])
        r = pod(S, energy, kmax)
        modes[f] = r.modes.T
        info[f] = {"modes": r.k, "energy": r.energy, "singular_values": r.singular_values[:60].tolist()}
    n_u, n_mu, n_p = snap.n_u, snap.n_mu, snap.n_p
    Vu = modes["u"]
    n_sup = 0
    beta = {}
    case = snap.protocol["case"]
    if with_supremizers and modes["p"].shape[1]:
        A, B, uf, _ = reference_blocks(case, level)
        beta["without_supremizers"], beta["fom_on_pressure_space"] = inf_sup(Vu, modes["p"], A, B, uf)
        Ssup = _orthonormalise(supremizers(modes["p"], A, B, uf, n_u), Vu)
        n_sup = Ssup.shape[1]
        Vu = np.concatenate([Vu, Ssup], axis=1)
        beta["with_supremizers"], _ = inf_sup(Vu, modes["p"], A, B, uf)
    n = n_u + n_mu + n_p
    ku, km, kp = Vu.shape[1], modes["mu"].shape[1], modes["p"].shape[1]
    V = np.zeros((n, ku + km + kp))
    V[:n_u, :ku] = Vu
    V[n_u:n_u + n_mu, ku:ku + km] = modes["mu"]
    V[n_u + n_mu:, ku + km:] = modes["p"]
    blocks = {"u": (0, ku), "mu": (ku, ku + km), "p": (ku + km, ku + km + kp)}
    meta = {"pod": info, "inf_sup": beta, "n_train": int(tr.X.shape[0]), "dataset_hash": snap.spec_hash,
            "energy": energy, "fom_solver": dict(snap.protocol.get("solver") or {})}
    return GalerkinROM(case, level, {"kind": snap.protocol["kind"], "options": snap.protocol["options"],
                                     "label": snap.protocol["label"]},
                       V, blocks, n_sup, snap.box, meta=meta)


# ---------------------------------------------------------------------------- online solve
class _Reduced:
    """The problem objects of one specimen: the problem that evaluates the residual
    (under ECSW only on the sampled elements, whose internal variables are the only ones
    carried), the element dof maps of the evaluated blocks, and the dofs the online phase
    touches: those of the evaluated elements, of the contact surface and of the ZP-OP
    interface (volumes, :mod:`oomech.fom.enclosed`). Unknowns are reconstructed on these
    dofs only: per Newton iteration the cost grows with the mesh only through O(n) vector
    fills (the specimen's spaces are still built once, on the whole mesh)."""

    def __init__(self, rom: GalerkinROM, params, geometry, penalty):
        self.cm = mesh_mod.build(rom.case, geometry, rom.level)
        S = spaces.build_spaces(self.cm)
        if S.n_dofs != rom.V.shape[0]:
            raise InputError("rom", f"basis has {rom.V.shape[0]} rows, the {rom.level} {rom.case} mesh {S.n_dofs} dofs")
        self.params = params if isinstance(params, Parameters) else Parameters(params or {})
        self.S = S
        self.penalty = penalty
        Se = _sampled_spaces(rom, S) if rom.hyper_reduced else S
        self.evp = problem.CellProblem(Se, self.params, penalty, None)
        e = self.evp.spaces
        self.dofs = [np.concatenate([e.zp.udofs, e.zp.qdofs], axis=1),
                     np.concatenate([e.op.udofs, e.op.qdofs], axis=1), e.surface.udofs]
        self.enclosed = enclosed.enclosed_volumes(S)
        extra = [S.mu_offset + self.evp.surface_vertices]
        if self.enclosed is not None:
            extra.append(self.enclosed.u_dofs)
        self.touched = np.unique(np.concatenate([d.ravel() for d in self.dofs] + extra))
        self.loc = [np.searchsorted(self.touched, d) for d in self.dofs]
        self.Vt = np.ascontiguousarray(rom.V[self.touched])
        self.nonzero_t = np.any(self.Vt != 0.0, axis=1)
        self.Vd = self.gathered(self.Vt)         # element rows of the basis, fixed for the run

    @property
    def full(self):
        """The FOM problem on every element (built on first use: ECSW training)."""
        if not hasattr(self, "_full"):
            self._full = self.evp if self.evp.spaces is self.S else \
                problem.CellProblem(self.S, self.params, self.penalty, self.evp.obstacles_at)
        return self._full

    def set_obstacles(self, f):
        self.evp.obstacles_at = f
        if hasattr(self, "_full"):
            self._full.obstacles_at = f

    def expand(self, a) -> np.ndarray:
        """The unknowns on the touched dofs (zero elsewhere) for coefficients a."""
        x = np.zeros(self.S.n_dofs)
        x[self.touched] = self.Vt @ a
        return x

    def volumes(self, x):
        return self.enclosed.volumes(x, self.S.n_u) if self.enclosed is not None else self.full.volumes(x)

    def gathered(self, V):
        """The basis rows of every evaluated element block, [(ne, m, k), ...]; V is a full
        basis (n_dofs rows) or its rows on the touched dofs."""
        idx = self.dofs if V.shape[0] == self.S.n_dofs else self.loc
        return [V[d] for d in idx]

    def reduced_jacobian(self, coo, Vf, V=None):
        """Vf^T K V from the element blocks (COO values of the evaluation): test functions
        without the constrained rows, trial functions the full basis (the constrained dofs
        move with a and the free residuals depend on them). Vf and V are bases (n, k) or
        their :meth:`gathered` element rows (cached by the caller: gathering costs more
        than the products)."""
        V = Vf if V is None else V
        Vfd = self.gathered(Vf) if isinstance(Vf, np.ndarray) else Vf
        Vd = self.gathered(V) if isinstance(V, np.ndarray) else V
        k1, k2 = Vfd[0].shape[-1], Vd[0].shape[-1]
        out = np.zeros((k1, k2))
        pos = 0
        for d, a, b in zip(self.dofs, Vfd, Vd):
            m = d.shape[1]
            Ke = coo[pos:pos + d.shape[0] * m * m].reshape(d.shape[0], m, m)
            pos += d.shape[0] * m * m
            out += a.reshape(-1, k1).T @ np.matmul(Ke, b).reshape(-1, k2)
        return out

    def mu_diagonal(self, coo):
        """max |K_mu,mu| diagonal entry of the evaluated ZP element blocks (the scale of
        the penalty on constrained mu dofs)."""
        d = self.dofs[0]
        m = d.shape[1]
        Ke = coo[: d.shape[0] * m * m].reshape(d.shape[0], m, m)
        return float(np.max(np.abs(np.diagonal(Ke[:, 12:, 12:], axis1=1, axis2=2)), initial=1e-300))


def _sampled_spaces(rom: GalerkinROM, S):
    """The specimen's spaces restricted to the ROM's sample (rows checked against the mesh)."""
    for name, rows, blk in (("zp_rows", rom.zp_rows, S.zp), ("op_rows", rom.op_rows, S.op)):
        n = blk.shape[0] * (blk.shape[1] if rom.sampling == "point" else 1)
        if rows.size and (rows.min() < 0 or rows.max() >= n):
            raise InputError(name, f"sampled {rom.sampling}s must lie in [0, {n - 1}] on the {rom.level} mesh, "
                                   f"got [{rows.min()}, {rows.max()}]")
    return S.sampled(rom.zp_rows, rom.zp_weights, rom.op_rows, rom.op_weights, unit=rom.sampling)


def _newton(R, rom, state, time, a0, kappa_rel=KAPPA_REL):
    tol = tolerances.get()
    tv = R.touched
    free = R.evp.free_mask(state)[tv]
    Vf = R.Vt.copy()
    Vf[~free] = 0.0
    cons = np.nonzero(~free & R.nonzero_t)[0]
    Vc = R.Vt[cons]
    Vd, Vfd = R.Vd, R.gathered(Vf)
    su, eu = rom.blocks["u"]
    Vu = R.Vt[:, su:eu]
    du_max = tol.reduced_newton_max_du * R.cm.geometry.D
    a = a0.copy()
    kappa = None
    history = []
    guess = None

    def evaluate(a):
        x = R.expand(a)
        return x, R.evp.evaluate(x, state, time, s_guess=guess)

    def reduced(x, ev):
        return Vf.T @ ev.residual[tv] + kappa * (Vc.T @ x[tv[cons]])

    def norms(r):
        return float(np.max(np.abs(r[su:eu]), initial=0.0)), float(np.max(np.abs(r[eu:]), initial=0.0))

    x, ev = evaluate(a)
    for it in range(tol.newton_maxiter + 1):
        if not np.all(np.isfinite(ev.residual)):
            return a, False, it, history, ev, "non-finite residual"
        if not ev.viscous_ok:
            return a, False, it, history, ev, "local viscous update did not converge"
        if kappa is None:
            kappa = kappa_rel * R.mu_diagonal(ev.coo)
            ref_u = max(tol.newton_atol_force / tol.reduced_newton_rtol, ev.scale_u)
            ref_q = max(tol.newton_atol_volume / tol.reduced_newton_rtol, ev.scale_q)
        r = reduced(x, ev)
        ru, rq = norms(r)
        history.append((ru, rq))
        ref_u, ref_q = max(ref_u, ev.scale_u), max(ref_q, ev.scale_q)
        if ru <= max(tol.reduced_newton_rtol * ref_u, tol.newton_atol_force) and \
                rq <= max(tol.reduced_newton_rtol * ref_q, tol.newton_atol_volume):
            return a, True, it, history, ev, ""
        if it == tol.newton_maxiter:
            break
        Kr = R.reduced_jacobian(ev.coo, Vfd, Vd) + kappa * (Vc.T @ Vc)
        try:
            da = np.linalg.solve(Kr, -r)
        except np.linalg.LinAlgError as exc:
            return a, False, it, history, ev, f"reduced linear solve failed: {exc}"
        merit0 = ru / ref_u + rq / ref_q
        guess = ev.s
        du = float(np.max(np.abs(Vu @ da[su:eu]), initial=0.0))
        alpha, best = (min(1.0, du_max / du) if du > 0.0 else 1.0), None
        for k in range(tol.linesearch_max + 1):
            xt, trial = evaluate(a + alpha * da)
            if np.all(np.isfinite(trial.residual)) and trial.viscous_ok:
                tu, tq = norms(reduced(xt, trial))
                merit = tu / ref_u + tq / ref_q
                if best is None or merit < best[0]:
                    best = (merit, alpha, xt, trial)
                if merit < (tol.linesearch_growth if k == 0 else 1.0 - 1e-4 * alpha) * merit0:
                    break
            alpha *= 0.5
        if best is None:
            return a, False, it, history, ev, "no finite trial point in the line search"
        _, alpha, x, ev = best
        a = a + alpha * da
    return a, False, tol.newton_maxiter, history, ev, f"reduced Newton did not converge in {tol.newton_maxiter} iterations"


def integrate(rom: GalerkinROM, params=None, geometry=None, protocol=None, stepping=None, keep_fields=False,
              penalty=None, record=None, progress=None, step_times=None, max_wall=None, solver=None):
    """Run the reduced model over ``protocol`` (default: the training protocol). Returns
    (trajectory, problem objects, protocol). ``record`` (a list) collects (state_n, x, time)
    of every converged step, the training data of ECSW. ``step_times`` (e.g. a FOM run's
    ``step_time``) replaces the adaptive step control by these steps (each still cut on
    failure), for comparisons at identical time discretisation. ``max_wall`` (s) stops a
    run that takes longer (status failed, what converged is kept): a too small basis may
    crawl through contact onset in ever smaller steps. ``solver``: a FOM solver table
    (default: the one of the training snapshots, ``rom.meta["fom_solver"]``)."""
    table = rom.meta.get("fom_solver", {}) if solver is None else solver
    tol, step = solver_table.solver_settings(table)
    with tolerances.override(**tol):
        return _integrate(rom, params, geometry, protocol, stepping, keep_fields, penalty, record, progress,
                          step_times, max_wall, step)


def _integrate(rom, params, geometry, protocol, stepping, keep_fields, penalty, record, progress, step_times,
               max_wall, step):
    geometry = geometry or mesh_mod.Geometry()
    R = _Reduced(rom, params, geometry, DEFAULT_PENALTY if penalty is None else penalty)
    geo = R.cm.geometry
    if protocol is None:
        protocol = ProtocolSpec(rom.protocol["kind"], tuple((k, v) for k, v in rom.protocol["options"])).build(geo.D)
    place = obstacles(rom.case, geo)
    R.set_obstacles(lambda t: place(float(protocol(t))))
    stepping = dataclasses.replace(stepping or solver.Stepping(), **step)
    R.time_attrs = time_integration_attrs(stepping, step_times is not None)
    st = R.evp.initial_state()
    st = dataclasses.replace(st, in_contact=R.evp.contact_status(st.x, 0.0))
    a = np.zeros(rom.k)
    records = [solver.StepRecord(0.0, 0.0, tuple(0.0 for _ in place(0.0)), R.volumes(st.x), 0, 0.0, 0.0,
                                 st.x.copy() if keep_fields else None)]

    def attempt(t, t_next, moving, history):
        a0 = solver.predictor(a, history, t_next - t, moving)
        out = _newton(R, rom, st, t_next, a if a0 is None else a0)
        if not out[1] and a0 is not None:
            out = _newton(R, rom, st, t_next, a)
        a_new, ok, its, _, ev, why = out
        return ok, its, why, (a_new, its, ev)

    def accept(t, t_next, result):
        nonlocal st, a
        a_new, its, ev = result
        x = R.expand(a_new)
        if record is not None:
            record.append((st, x, t_next))
        st = State(t_next, x, ev.s, ev.J, R.evp.contact_status(x, t_next), ev.extra)
        before, a = a, a_new
        records.append(solver.StepRecord(t_next, float(protocol(t_next)), ev.forces, R.volumes(x), its,
                                         t_next - t, 0.0, rom.reconstruct(a_new) if keep_fields else None))
        return before

    error = solver.local_error_control(stepping, records, lambda res: (res[2].forces, R.volumes(R.expand(res[0]))))
    status, reason, n_cuts = solver.march(protocol, stepping, attempt, accept, progress, step_times, max_wall,
                                          error=error)
    traj = solver.Trajectory(records, status, reason, n_cuts, {"evaluate": 0.0, "solve": 0.0}, st)
    return traj, R, protocol


def simulate(rom: GalerkinROM, case=None, protocol=None, params=None, geometry=None, fields=False, sample_rate=10.0,
             progress=None, step_times=None, stepping=None, max_wall=None, solver=None):
    """The FOM's Dataset schema from the reduced model (``model="rom"`` of the common API)."""
    if case is not None and case != rom.case:
        raise InputError("case", f"this ROM was built for {rom.case}, not {case}")
    params = dict(params or {})
    geo_keys = {k: params.pop(k) for k in ("D", "t_zp") if k in params}
    if geo_keys:
        g0 = mesh_mod.Geometry()
        geometry = mesh_mod.Geometry(D=geo_keys.get("D", g0.D), t_zp=geo_keys.get("t_zp", g0.t_zp))
    if isinstance(protocol, str):
        protocol = protocol_mod.named(protocol, (geometry or mesh_mod.Geometry()).D)
    t0 = _time.perf_counter()
    traj, R, prot = integrate(rom, params, geometry, protocol, keep_fields=fields, progress=progress,
                              step_times=step_times, stepping=stepping, max_wall=max_wall, solver=solver)
    wall = _time.perf_counter() - t0
    return trajectory_dataset(traj, rom.case, prot, R.params, R.cm, R.S, R.evp.timers, R.evp.penalty, sample_rate,
                              wall, fields, model="rom",
                              extra_attrs={"rom_kind": "POD-Galerkin" + (f" + ECSW ({rom.sampling}s)"
                                                                         if rom.hyper_reduced else ""),
                                           "rom_modes": rom.k, **R.time_attrs,
                                           "rom_sampling": rom.sampling if rom.hyper_reduced else "none",
                                           "rom_sampled": int(0 if rom.zp_rows is None
                                                              else rom.zp_rows.size + rom.op_rows.size)})


# ---------------------------------------------------------------------------- ECSW
def sparse_nnls(G, b, tol, max_columns=None):
    """Sparse non-negative xi with ||G xi - b|| <= tol ||b|| (greedy active set: add the
    columns most correlated with the residual, re-solve the NNLS on the active set; the
    ECSW training problem). While the active set is small one column is added per pass;
    later up to an eighth of its size at once, which keeps the cost of the re-solves
    near linear in the final size. Returns (xi, relative residual)."""
    n = G.shape[1]
    xi = np.zeros(n)
    active = []
    r = b.copy()
    nb = np.linalg.norm(b)
    max_columns = max_columns or n
    while np.linalg.norm(r) > tol * nb and len(active) < max_columns:
        score = G.T @ r
        score[active] = -np.inf
        batch = min(max(1, len(active) // 8), max_columns - len(active))
        best = np.argsort(score)[::-1][:batch]
        best = [int(j) for j in best if score[j] > 0]
        if not best:
            break
        active += best
        sol, _ = nnls(G[:, active], b, maxiter=50 * len(active))
        xi[:] = 0.0
        xi[active] = sol
        active = [c for c in active if xi[c] > 0]
        r = b - G @ xi
    return xi, float(np.linalg.norm(r) / nb)


def ecsw_matrix(rom: GalerkinROM, runs, unit: str = "element"):
    """G (rows: reduced-residual components of every training step, normalised per step;
    columns: ZP then OP elements, or with ``unit="point"`` ZP then OP quadrature points,
    index e * nq + q) from recorded plain-Galerkin runs [(R, [(state_n, x, t), ...]), ...]."""
    rows = []
    for R, rec in runs:
        if unit == "point":       # the same problem with every point a one-point element
            P = problem.CellProblem(R.S.pointwise(), R.params, R.penalty, R.evp.obstacles_at)
            dofs = [np.concatenate([b.udofs, b.qdofs], axis=1) for b in (P.spaces.zp, P.spaces.op)]
        else:
            P, dofs = R.full, R.dofs[:2]
        for st_n, x, t in rec:
            st = st_n.pointwise() if unit == "point" else st_n
            ev = P.evaluate(x, st, t, jacobian=False, element_residuals=True)
            free = P.free_mask(st)
            Vf = rom.V.copy()
            Vf[~free] = 0.0
            cols = []
            for d, re in zip(dofs, ev.elements):
                cols.append(np.einsum("eak,ea->ke", Vf[d], re))
            g = np.concatenate(cols, axis=1)
            nrm = np.linalg.norm(g.sum(axis=1))
            rows.append(g / max(nrm, 1e-300))
    return np.concatenate(rows, axis=0)


@dataclasses.dataclass(frozen=True)
class ECSWTraining:
    """The ECSW training problem of one set of plain-Galerkin runs: G (rows: reduced-
    residual components of every recorded step, normalised per step; columns: ZP then OP
    elements or points), for any number of tolerances (:func:`sampled`)."""
    G: np.ndarray
    unit: str
    zp_shape: tuple               # (elements, points per element)
    op_shape: tuple
    k: int                        # reduced dimension (rows per step)
    failed: tuple = ()            # reasons of training runs that did not finish


def ecsw_training(rom: GalerkinROM, params_list, geometries=None, protocol=None, every=1, progress=None,
                  unit: str = "element") -> ECSWTraining:
    """Plain-Galerkin runs at ``params_list`` over ``protocol`` (default: the training
    protocol), every ``every``-th step recorded, and their ECSW matrix."""
    _checked_unit(unit)              # before the training runs, not after
    rom0 = rom.without_sampling()
    runs, failed = [], []
    for i, p in enumerate(params_list):
        rec = []
        traj, R, _ = integrate(rom0, p, None if geometries is None else geometries[i], protocol, record=rec)
        rec = rec[::max(int(every), 1)]
        if traj.status != "ok":
            log.warning("ECSW training run %d failed (%s); its converged steps are used", i, traj.reason)
            failed.append(traj.reason)
        runs.append((R, rec))
        if progress:
            progress(i + 1, len(params_list))
    S = runs[0][0].S
    return ECSWTraining(ecsw_matrix(rom0, runs, unit), unit, tuple(S.zp.shape[:2]), tuple(S.op.shape[:2]), rom0.k,
                        tuple(failed))


def sampled(rom: GalerkinROM, training: ECSWTraining, tol: float) -> GalerkinROM:
    """A copy of ``rom`` with the ECSW sample and weights that meet ``tol`` on ``training``
    (neither argument is modified)."""
    if training.k != rom.k:
        raise InputError("rom", f"the ECSW training has {training.k} reduced dofs, the basis {rom.k}")
    G, unit = training.G, training.unit
    xi, res = sparse_nnls(G, G.sum(axis=1), tol)
    zp_shape, op_shape = training.zp_shape, training.op_shape
    n_zp = zp_shape[0] * (zp_shape[1] if unit == "point" else 1)
    sel = np.nonzero(xi > 0)[0]
    zp = sel[sel < n_zp]
    op = sel[sel >= n_zp] - n_zp
    return rom.without_sampling().with_sampling(
        zp, xi[zp], op, xi[n_zp + op], sampling=unit,
        ecsw={"tol": tol, "residual": res, "unit": unit, "training_steps": int(G.shape[0] // training.k),
              "zp_sampled": int(zp.size), "op_sampled": int(op.size), "zp_of": int(n_zp), "of": int(G.shape[1]),
              # the evaluated elements (a point sample touches fewer)
              "zp_elements": int(np.unique(zp // zp_shape[1]).size if unit == "point" else zp.size),
              "op_elements": int(np.unique(op // op_shape[1]).size if unit == "point" else op.size),
              "of_elements": int(zp_shape[0] + op_shape[0]),
              # reasons of training runs that stopped early (their converged steps were used)
              "training_failed": [str(r) for r in training.failed]})


def training_inputs(snap, n: int | None = None):
    """(parameter dicts, geometries) of the first ``n`` training samples of ``snap``
    (``rom.regression.Snapshots``): the inputs of :func:`train_ecsw`'s runs, geometry split
    off the parameters (inputs not varied at their defaults)."""
    tr = snap.where("train")
    names = list(snap.box.names)
    g0 = mesh_mod.Geometry()
    params, geometries = [], []
    for x in tr.X[:n]:
        p = dict(zip(names, (float(v) for v in x)))
        geometries.append(mesh_mod.Geometry(D=p.pop("D", g0.D), t_zp=p.pop("t_zp", g0.t_zp)))
        params.append(p)
    return params, geometries


def train_ecsw(rom: GalerkinROM, params_list, geometries=None, tol=1e-3, protocol=None, every=1,
               progress=None, unit: str = "element") -> GalerkinROM:
    """ECSW sample and weights from plain-Galerkin runs at ``params_list`` over
    ``protocol`` (default: the training protocol), using every ``every``-th step. ``unit``:
    sample whole elements, or single quadrature points ("point": the empirical quadrature
    of EQP with ECSW's non-negative weights; a finer choice, so fewer points to evaluate
    than whole elements would carry). :func:`ecsw_training` and :func:`sampled` apart
    serve several tolerances from one set of training runs."""
    return sampled(rom, ecsw_training(rom, params_list, geometries, protocol, every, progress, unit), tol)
