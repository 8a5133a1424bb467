"""The discrete coupled problem of one time step: residual and consistent Jacobian.

Unknowns x = [u, mu, p] (see :mod:`oomech.fom.spaces`). With w = 2 pi R dA, the
residuals are (MODEL.md §3-5; backward Euler over dt)

* momentum  R_u = int (P_m - mu J F^{-T}) : dF w  [ZP]
              + int (P_iso + p J F^{-T}) : dF w  [OP] + int eps <pen> dpen . du w_s,
* fluid     R_mu = -int N (J - J_n) w - dt int Grad N . (k J C^{-1} Grad mu) w,
  i.e. -dt times the weak form of J' + Div Q = 0 with Q = -k J C^{-1} Grad mu, so the
  Jacobian is symmetric where the physics is (saddle-point form),
* ooplasm   R_p = int N ((J - 1) - p / kappa) w.

Boundary conditions: u_r = 0 on the axis, u_z = 0 on z = 0 (compression), mu = 0 on
the free ZP surface (switching to no flux at vertices in contact), no flux elsewhere
and across the ZP-OP interface (mu and p are separate fields there).
"""
from __future__ import annotations

import dataclasses
import time as _time

import numpy as np

from oomech.fom import blocks as element_blocks
from oomech.fom import contact as contact_law
from oomech.fom import fibres, forms, ooplasm, permeability, zona
from oomech.fom.assembly import Scatter, scatter_vector
from oomech.fom.spaces import Spaces, pointwise_array


@dataclasses.dataclass(frozen=True)
class State:
    """Converged state at a time: unknowns and the ZP internal variables."""

    time: float
    x: np.ndarray
    s: np.ndarray          # (ne, nq, n_families) fibre variables at ZP points
    J: np.ndarray          # (ne, nq) J at ZP points (for the fluid balance)
    in_contact: np.ndarray  # (n_surface_vertices,) bool, sets the mu boundary condition
    extra: dict = dataclasses.field(default_factory=dict)   # internal variables of optional effects

    def pointwise(self) -> "State":
        """The same state for the problem on ``Spaces.pointwise()`` (every quadrature
        point a one-point element): internal variables over (elements * points, 1, ...)."""
        return dataclasses.replace(self, s=pointwise_array(self.s), J=pointwise_array(self.J),
                                   extra={k: pointwise_array(v) for k, v in self.extra.items()})


@dataclasses.dataclass
class Evaluation:
    residual: np.ndarray
    coo: np.ndarray | None
    s: np.ndarray
    J: np.ndarray
    viscous_ok: bool
    forces: tuple
    scale_u: float
    scale_q: float
    friction_work: float = 0.0     # work of the friction tractions over the step (pJ)
    extra: dict = dataclasses.field(default_factory=dict)   # updated internal variables of effects
    #: with ``element_residuals=True``: local residuals before assembly,
    #: (ZP [ru | rq] (ne, 15), OP [ru | rp] (ne, 15)), rows in the order of the blocks
    elements: tuple | None = None


class CellProblem:
    """Materials, fibres and spaces of one specimen; evaluates steps. Holds no time state."""

    def __init__(self, spaces: Spaces, params, penalty: float, obstacles_at, smoothing: float = 0.0):
        sp = params.solver()
        self.spaces = spaces
        self.params = params
        self.zona = zona.from_params(sp)
        self.ooplasm = ooplasm.from_params(sp)
        self.perm = permeability.from_params(sp)
        self.penalty = float(penalty)
        self.mu_f = float(sp.get("mu_f", 0.0))
        self.slip_reg = float(sp.get("slip_reg", 0.05))
        self.op_visc = ooplasm.maxwell_from_params(sp)          # None unless the effect is on
        self.damage = zona.damage_from_params(sp)                # None unless the effect is on
        self._zona_eq = dataclasses.replace(self.zona, c_fd=0.0)  # drives the damage
        #: accumulated wall time of the constitutive updates and of the rest of assembly
        self.timers = {"constitutive": 0.0, "assembly": 0.0}
        self.smoothing = float(smoothing)
        self.obstacles_at = obstacles_at          # callable(time) -> tuple of obstacles
        self.families = fibres.fibre_families(int(sp["N"]), paired=True)
        zp = spaces.zp
        geo = spaces.mesh.geometry
        t_hat = (np.hypot(zp.R, zp.Z) - geo.R_in) / geo.t_zp
        theta = fibres.inclination_from_params(np.clip(t_hat, 0.0, 1.0), sp)
        frame = fibres.spherical_frame_axisym(zp.R, zp.Z)
        self.M = fibres.fibre_directions(theta, frame, self.families)      # (ne, nq, n, 3)
        # through-thickness direction of the ZP (radial; along z in the column test)
        if spaces.mesh.case == "column":
            self.N_thick = np.broadcast_to(np.array([0.0, 1.0]), zp.R.shape + (2,))
        else:
            rr = np.hypot(zp.R, zp.Z)
            self.N_thick = np.stack([zp.R / rr, zp.Z / rr], axis=-1)
        surf = spaces.surface
        self.surface_vertices = np.unique(surf.mu_vertices)   # local mu indices on the surface
        self.scatter = Scatter(spaces.n_dofs, [np.concatenate([zp.udofs, zp.qdofs], axis=1),
                                               np.concatenate([spaces.op.udofs, spaces.op.qdofs], axis=1),
                                               surf.udofs])
        self._fixed_u = spaces.dirichlet_u()
        if spaces.mesh.case == "indentation":
            # rigid-body mode along z: the support holds the lower pole (documented choice)
            pole = np.nonzero((spaces.node_xy[0] == 0.0)
                              & np.isclose(spaces.node_xy[1], -geo.R_out))[0]
            self._fixed_u = np.unique(np.concatenate([self._fixed_u, 2 * pole + 1]))

    # ------------------------------------------------------------------ state
    def initial_state(self) -> State:
        zp = self.spaces.zp
        s = np.ones(zp.shape + (self.families.n,))
        extra = {}
        if self.op_visc is not None:
            shp = self.spaces.op.shape + (3, 3)
            extra["op_Q"], extra["op_S"] = np.zeros(shp), np.zeros(shp)
        if self.damage is not None:
            extra["zp_psi_max"] = np.zeros(zp.shape)
        return State(0.0, np.zeros(self.spaces.n_dofs), s, np.ones(zp.shape),
                     np.zeros(self.surface_vertices.size, dtype=bool), extra)

    def free_mask(self, state: State) -> np.ndarray:
        free = np.ones(self.spaces.n_dofs, dtype=bool)
        free[self._fixed_u] = False
        if self.spaces.mesh.case == "column":      # porous platen: the top always drains
            drained = self.surface_vertices
        else:
            drained = self.surface_vertices[~state.in_contact]
        free[self.spaces.mu_offset + drained] = False
        return free

    def contact_status(self, x, time) -> np.ndarray:
        """Surface vertices in contact with any obstacle at configuration x."""
        sp = self.spaces
        verts = sp.mu_vertices[self.surface_vertices]            # global vertex ids
        pos = sp.node_xy[:, verts].T + x[: sp.n_u].reshape(-1, 2)[verts]
        on = np.zeros(verts.size, dtype=bool)
        for ob in self.obstacles_at(time):
            on |= ob.penetration(pos)[0] > 0.0
        return on

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, x, state: State, time: float, jacobian: bool = True, s_guess=None,
                 element_residuals: bool = False) -> Evaluation:
        """Residual, Jacobian (COO values) and updated internal variables at x.

        ``s_guess`` (the ZP fibre variables of a nearby iterate of the same step) only
        warm-starts the local viscous update; its root is unique."""
        # trial points of a diverging iteration may overflow; the caller rejects
        # non-finite residuals, so the floating-point warnings carry no information
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            return self._evaluate(x, state, time, jacobian, s_guess, element_residuals)

    def _step_start_F(self, state: State):
        """The ZP points' deformation gradient at the step's start (the path of the fibre
        sub-steps), computed once per committed state, not at every Newton iteration."""
        cached = getattr(self, "_F_n", None)
        if cached is None or cached[0] is not state.x:
            zp = self.spaces.zp
            cached = (state.x, forms.deformation_gradient(zp.Bu, state.x[zp.udofs])[1].reshape(-1, 3, 3))
            self._F_n = cached
        return cached[1]

    def _evaluate(self, x, state: State, time: float, jacobian: bool, s_guess=None,
                  element_residuals: bool = False) -> Evaluation:
        t_start = _time.perf_counter()
        sp = self.spaces
        dt = time - state.time
        n = sp.n_dofs
        res = np.zeros(n)
        absres = np.zeros(n)
        blocks = []
        # ---- ZP
        zp = sp.zp
        u_loc, q_loc = x[zp.udofs], x[zp.qdofs]
        F5, F = forms.deformation_gradient(zp.Bu, u_loc)
        ne, nq = zp.shape
        nf = self.families.n
        tc = _time.perf_counter()
        F_n = self._step_start_F(state) if self.zona.follows_path() else None
        r = self.zona.response(F.reshape(-1, 3, 3), self.M.reshape(-1, nf, 3), self.families,
                               state.s.reshape(-1, nf), dt,
                               None if s_guess is None else s_guess.reshape(-1, nf), F_n, tangent=jacobian)
        t_const = _time.perf_counter() - tc
        shp = (ne, nq)
        J, cof5, dcof = forms.volume_map(F)
        mu = np.einsum("eqa,ea->eq", zp.Nq, q_loc)
        G = np.einsum("eqad,ea->eqd", zp.Gq, q_loc)
        extra = {}
        P_m = r.P.reshape(shp + (3, 3))
        A_m = r.A.reshape(shp + (3, 3, 3, 3)) if jacobian else None
        if self.damage is not None:
            eq = self._zona_eq
            args = (F.reshape(-1, 3, 3), self.M.reshape(-1, nf, 3), self.families, r.s.reshape(-1, nf))
            psi = eq.energy(*args).reshape(shp)
            P_e = eq.stress(*args).P.reshape(shp + (3, 3))
            P_m, A_m, extra["zp_psi_max"] = self.damage.apply(psi, state.extra["zp_psi_max"], P_m, A_m, P_e)
        P5 = forms.to5(P_m) - mu[..., None] * cof5
        k, dk = self.perm.k_and_derivative(J)
        Q, dQ5, dQG = forms.darcy(F, J, k, dk, G, self.N_thick, self.perm.ratio)
        A = forms.tangent55(A_m, -mu, dcof) if jacobian else None
        ru, rq, au, aq, K = element_blocks.mixed(zp.w, zp.Bu, zp.Nq, P5, cof5, J - state.J, np.abs(J - state.J), -1.0,
                                                 A, flux=(zp.Gq, Q, dQ5, dQG, dt))
        res += scatter_vector(n, zp.udofs, ru) + scatter_vector(n, zp.qdofs, rq)
        elem = [np.concatenate([ru, rq], axis=1)] if element_residuals else None
        absres += scatter_vector(n, zp.udofs, au) + scatter_vector(n, zp.qdofs, aq)
        if jacobian:
            blocks.append(K)
        # ---- OP
        op = sp.op
        u_loc, p_loc = x[op.udofs], x[op.qdofs]
        F5o, Fo = forms.deformation_gradient(op.Bu, u_loc)
        Jo, cof5o, dcofo = forms.volume_map(Fo)
        pr = np.einsum("eqa,ea->eq", op.Nq, p_loc)
        tc = _time.perf_counter()
        Pdev, Adev = self.ooplasm.deviatoric(Fo)
        if self.op_visc is not None:
            Pb, Ab, extra["op_Q"], extra["op_S"] = self.op_visc.branch(Fo, state.extra["op_Q"], state.extra["op_S"], dt)
            Pdev, Adev = Pdev + Pb, Adev + Ab
        t_const += _time.perf_counter() - tc
        P5o = forms.to5(Pdev) + pr[..., None] * cof5o
        kappa = self.ooplasm.kappa
        A = forms.tangent55(Adev, pr, dcofo) if jacobian else None
        ru, rp, au, ap, K = element_blocks.mixed(op.w, op.Bu, op.Nq, P5o, cof5o, (Jo - 1.0) - pr / kappa,
                                                 np.abs(Jo - 1.0) + np.abs(pr) / kappa, 1.0, A, mass=-1.0 / kappa)
        res += scatter_vector(n, op.udofs, ru) + scatter_vector(n, op.qdofs, rp)
        if elem is not None:
            elem.append(np.concatenate([ru, rp], axis=1))
        absres += scatter_vector(n, op.udofs, au) + scatter_vector(n, op.qdofs, ap)
        if jacobian:
            blocks.append(K)
        # ---- contact
        surf = sp.surface
        un = x[: sp.n_u].reshape(-1, 2)[surf.nodes]                      # (nf, 3, 2)
        xs = surf.X + np.einsum("fqa,fac->fqc", surf.N, un)
        rs = np.zeros((surf.nodes.shape[0], 6))
        Ks = np.zeros((surf.nodes.shape[0], 6, 6))
        forces = []
        w_fric = 0.0
        if self.mu_f > 0.0:
            xs_n = surf.X + np.einsum("fqa,fac->fqc", surf.N, state.x[: sp.n_u].reshape(-1, 2)[surf.nodes])
        for ob in self.obstacles_at(time):
            pc, rc, Kc, dpc, dc = contact_law.penalty(ob, xs, self.penalty, self.smoothing, with_dp=True)
            if self.mu_f > 0.0:
                rf, Kf, wf = contact_law.friction(pc, dpc, dc, xs, xs_n, contact_law.tangent(ob, xs_n),
                                                  self.mu_f, self.slip_reg)
                rc, Kc = rc + rf, Kc + Kf
                w_fric += float(np.sum(surf.w * wf))
            rs += np.einsum("fq,fqa,fqc->fac", surf.w, surf.N, rc).reshape(-1, 6)
            forces.append(float(np.sum(surf.w * rc[..., 1])))
            if jacobian:
                Ks += forms.contract("fq,fqa,fqcd,fqb->facbd", surf.w, surf.N, Kc, surf.N).reshape(-1, 6, 6)
        res += scatter_vector(n, surf.udofs, rs)
        absres += scatter_vector(n, surf.udofs, np.abs(rs))
        if jacobian:
            blocks.append(Ks.reshape(Ks.shape[0], -1))
        coo = np.concatenate([b.ravel() for b in blocks]) if jacobian else None
        s_new = r.s.reshape(state.s.shape)
        nu = sp.n_u
        self.timers["constitutive"] += t_const
        self.timers["assembly"] += _time.perf_counter() - t_start - t_const
        return Evaluation(res, coo, s_new, J, bool(np.all(r.converged)), tuple(forces),
                          float(np.max(absres[:nu])), float(np.max(absres[nu:])) if n > nu else 0.0, w_fric, extra,
                          None if elem is None else tuple(elem))

    def outflow(self, ev: Evaluation, state: State) -> float:
        """Fluid volume that left the ZP over the step (µm³): the sum of the fluid
        residuals at the drained (mu = 0) dofs, i.e. their consistent reactions."""
        sp = self.spaces
        drained = ~self.free_mask(state)
        drained[: sp.mu_offset] = False
        drained[sp.p_offset:] = False
        return float(np.sum(ev.residual[drained]))

    # ------------------------------------------------------------------ observables
    def volumes(self, x):
        """Current volumes (2 pi int J R dA) of ZP and OP and their reference volumes."""
        out = []
        for blk in (self.spaces.zp, self.spaces.op):
            _, F = forms.deformation_gradient(blk.Bu, x[blk.udofs])
            out.append((float(np.sum(blk.w * forms.volume_map(F)[0])), float(np.sum(blk.w))))
        return out
