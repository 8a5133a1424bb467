"""Constitutive law of the zona pellucida solid matrix (Eq. 8-12 of Stracuzzi et al.).

Pure, vectorised functions of arrays at quadrature points:

* ``F``  (..., 3, 3) deformation gradient,
* ``M``  (..., n, 3) reference fibre directions (``oomech.fom.fibres``),
* ``w``  (n,) weights of the (1/N) sums (1/N, or 2/N for the paired half-set),
* ``s``  (..., n) non-equilibrium fibre variables: m_fd = s F M (MODEL.md §3), so
  lambda_fd = s lambda_f; s = 1 in the reference state and ds/dt = -Gamma s.

The energy is per unit reference volume of the mixture and the stresses are those of
the solid matrix (the total stress subtracts the fluid chemical potential). All
quantities in solver units (MPa, MPa s, ...).

Derivation notes. With h = dg/dC (g of Eq. 8b),
    h = c1 (I - J^{-2c2} C^{-1}) + sum_i w_i omega_i M_i (x) M_i,
    omega_i = [c_f <lam_i - 1>^{2c3-1} + c_fd s_i <s_i lam_i - 1>^{2c3-1}] / lam_i,
the second Piola stress is S = phi c0 e^{qg} h + phi J U'(J) C^{-1}, which pushes
forward to Eq. 10-11. The material tangent 2 dS/dC follows by differentiating h, and
the algorithmic tangent of the implicit (backward Euler) fibre update adds
2 sum_i dS/ds_i (x) ds_i/dC with ds/dC from the implicit function theorem.
"""
from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from oomech import tolerances
from oomech.fom import tensors as T
from oomech.fom import zona_kernel
from oomech.fom.barrier import barrier


def _mpow(x, e):
    """Macaulay power <x>^e, zero for x <= 0 (complex-safe: the branch uses Re x)."""
    pos = np.real(x) > 0.0
    return np.where(pos, np.where(pos, x, 1.0) ** e, 0.0)


class Kinematics(NamedTuple):
    C: np.ndarray
    J: np.ndarray
    Cinv: np.ndarray
    I1: np.ndarray
    lam: np.ndarray     # fibre stretches (..., n)
    mm: np.ndarray      # Voigt of M (x) M, (..., n, 6)
    #: the fibre stretch the non-equilibrium (fd) branch sees within a fibre sub-step along
    #: the path (None: ``lam``), with d lam_fd^2 / dC = share M (x) M (see :meth:`ZonaPellucida.response`)
    lam_fd: np.ndarray | None = None
    share: float = 1.0

    @property
    def stretch_fd(self) -> np.ndarray:
        return self.lam if self.lam_fd is None else self.lam_fd

    def on_path(self, lam2_n, share: float) -> "Kinematics":
        """The kinematics of a fibre sub-step that ends at ``share`` of the way from the
        squared stretches ``lam2_n`` (step start) to this state's (step end), linear in
        lam^2 (share 1: this state)."""
        if share >= 1.0:
            return self._replace(lam_fd=None, share=1.0)
        return self._replace(lam_fd=np.sqrt(lam2_n + share * (self.lam**2 - lam2_n)), share=float(share))


class Stress(NamedTuple):
    S: np.ndarray        # second Piola-Kirchhoff (..., 3, 3)
    P: np.ndarray        # first Piola-Kirchhoff (..., 3, 3)
    sigma: np.ndarray    # Cauchy (..., 3, 3)
    g: np.ndarray
    J: np.ndarray


class ViscousUpdate(NamedTuple):
    s: np.ndarray          # updated internal variables (..., n)
    ds_dC: np.ndarray      # (..., n, 6) Voigt components of ds_i/dC (symmetric tensors)
    converged: np.ndarray  # (...) bool
    iterations: int


class Response(NamedTuple):
    """Stress and algorithmic tangent after the implicit update over a step dt."""

    S: np.ndarray
    P: np.ndarray
    sigma: np.ndarray
    Cv: np.ndarray         # 2 dS/dC incl. the viscous update, Voigt (..., 6, 6)
    A: np.ndarray          # dP/dF (..., 3, 3, 3, 3)
    s: np.ndarray
    converged: np.ndarray
    iterations: int


@dataclasses.dataclass(frozen=True)
class ZonaPellucida:
    phi: float = 0.1
    q: float = 0.49558
    c0: float = 16.45e-3
    c1: float = 0.60281
    c2: float = 0.26454
    c3: float = 1.0523
    c_f: float = 113.68
    c_fd: float = 142.5
    nu: float = 2.1978
    beta: float = -156.0
    N: int = 32
    c_U: float = 16.45e-3
    xi_U: float = 0.05

    # ------------------------------------------------------------------ kinematics
    def kinematics(self, F, M, w=None) -> Kinematics:
        """Kinematic quantities. If ``w`` is a paired :class:`FibreFamilies` (axisymmetry,
        hoop = component 2), each kept family stands for itself and its partner with the
        hoop component of M flipped, so the hoop-meridian entries of M (x) M cancel."""
        C = T.right_cauchy_green(F)
        J = T.det3(F)
        Cinv = T.inv3(C)
        I1 = C[..., 0, 0] + C[..., 1, 1] + C[..., 2, 2]
        lam = np.sqrt(np.einsum("...ni,...ij,...nj->...n", M, C, M))
        mm = M[..., T.VOIGT[:, 0]] * M[..., T.VOIGT[:, 1]]
        if getattr(w, "paired", False):
            mm = mm.copy()
            mm[..., 4:6] = 0.0
        return Kinematics(C, J, Cinv, I1, lam, mm)

    def _g(self, kin, w, s):
        p = 2.0 * self.c3
        a = kin.lam - 1.0
        b = s * kin.stretch_fd - 1.0
        g_s = self.c1 * ((kin.I1 - 3.0) + (kin.J ** (-2.0 * self.c2) - 1.0) / self.c2)
        g_f = self.c_f / self.c3 * np.sum(w * _mpow(a, p), axis=-1)
        g_fd = self.c_fd / self.c3 * np.sum(w * _mpow(b, p), axis=-1)
        return g_s + g_f + g_fd

    # ------------------------------------------------------------------ energy
    def energy(self, F, M, w, s):
        """Psi_m per unit reference volume (Eq. 8a); complex-safe for complex-step checks."""
        kin = self.kinematics(F, M, w)
        w = _weights(w)
        g = self._g(kin, w, s)
        U = barrier(kin.J, self.phi, self.c_U, self.xi_U)[0]
        return self.phi * (self.c0 / (2.0 * self.q) * (np.exp(self.q * g) - 1.0) + U)

    # ------------------------------------------------------------------ stresses
    def _h(self, kin, w, s):
        p = 2.0 * self.c3
        lf = kin.stretch_fd
        omega = self.c_f * _mpow(kin.lam - 1.0, p - 1.0) / kin.lam \
            + kin.share * self.c_fd * s * _mpow(s * lf - 1.0, p - 1.0) / lf
        h_v = self.c1 * (T.to_voigt(np.broadcast_to(np.eye(3), kin.C.shape))
                         - kin.J[..., None] ** (-2.0 * self.c2) * T.to_voigt(kin.Cinv))
        h_v = h_v + np.einsum("n,...n,...na->...a", w, omega, kin.mm)
        return h_v

    def _second_piola(self, kin, w, s):
        g = self._g(kin, w, s)
        E = np.exp(self.q * g)
        h_v = self._h(kin, w, s)
        _, dU, d2U = barrier(kin.J, self.phi, self.c_U, self.xi_U)
        S_v = (self.phi * self.c0 * E)[..., None] * h_v + (self.phi * kin.J * dU)[..., None] * T.to_voigt(kin.Cinv)
        return S_v, h_v, g, E, dU, d2U

    def stress(self, F, M, w, s) -> Stress:
        """Matrix stresses at fixed internal variables."""
        kin = self.kinematics(F, M, w)
        w = _weights(w)
        S_v, _, g, _, _, _ = self._second_piola(kin, w, s)
        S = T.from_voigt(S_v)
        P = F @ S
        sigma = P @ np.swapaxes(F, -1, -2) / kin.J[..., None, None]
        return Stress(S, P, sigma, g, kin.J)

    def material_tangent(self, F, M, w, s):
        """S (..., 3, 3) and 2 dS/dC at fixed s in Voigt form (..., 6, 6)."""
        kin = self.kinematics(F, M, w)
        w = _weights(w)
        S_v, h_v, g, E, dU, d2U = self._second_piola(kin, w, s)
        return T.from_voigt(S_v), self._material_tangent(kin, w, s, h_v, E, dU, d2U)

    def _material_tangent(self, kin, w, s, h_v, E, dU, d2U):
        p = 2.0 * self.c3
        lam = kin.lam
        a = lam - 1.0
        b = s * lam - 1.0
        A = self.c_f * _mpow(a, p - 1.0) + self.c_fd * s * _mpow(b, p - 1.0)
        dA = (p - 1.0) * (self.c_f * _mpow(a, p - 2.0) + self.c_fd * s**2 * _mpow(b, p - 2.0))
        domega = dA / lam - A / lam**2
        ci = T.to_voigt(kin.Cinv)
        cici = T.outer_voigt(ci, ci)
        codot = T.sym_product_voigt(kin.Cinv)
        Jm = kin.J ** (-2.0 * self.c2)
        H = (self.c1 * Jm)[..., None, None] * (2.0 * self.c2 * cici + 2.0 * codot)
        H = H + np.einsum("n,...n,...na,...nb->...ab", w, domega / lam, kin.mm, kin.mm, optimize=True)
        Cv = (self.phi * self.c0 * E)[..., None, None] * (2.0 * self.q * T.outer_voigt(h_v, h_v) + H)
        J = kin.J
        Cv = Cv + (self.phi * (d2U * J + dU) * J)[..., None, None] * cici \
            - (2.0 * self.phi * dU * J)[..., None, None] * codot
        return Cv

    # ------------------------------------------------------------------ viscosity
    def _viscous(self, dt) -> bool:
        """Whether the fibres relax over a step dt at all."""
        return dt > 0.0 and np.isfinite(self.nu) and self.c_fd > 0.0

    def _viscous_terms(self, kin, w, s, s_n, g):
        """Pieces of r_i = s_i (1 + dt K_i e^{qg}) - s_n,i, Gamma_i = K_i e^{qg} (Eq. 12).

        K_i = phi c0 X_i tr(sigma_fd^i) / (N nu) with X_i = exp(-beta (1/s_n,i - 1)) taken
        at the start of the step (see :meth:`update`).
        """
        p = 2.0 * self.c3
        lam = kin.stretch_fd
        b = s * lam - 1.0
        bp1 = _mpow(b, p - 1.0)
        bp2 = _mpow(b, p - 2.0)
        pref = self.phi * self.c0 / (self.N * self.nu)
        X = np.exp(np.minimum(-self.beta * (1.0 / s_n - 1.0), 700.0))
        Tfd = self.c_fd * s * lam * bp1                    # tr sigma_fd (Eq. 12)
        K = pref * X * Tfd
        dK_ds = pref * X * self.c_fd * lam * (bp1 + s * (p - 1.0) * bp2 * lam)
        dK_dlam = pref * X * self.c_fd * s * (bp1 + (p - 1.0) * bp2 * s * lam)
        dg_ds = 2.0 * self.c_fd * w * bp1 * lam
        E = np.exp(self.q * g)
        return K, dK_ds, dK_dlam, dg_ds, E

    def implicit_x(self) -> bool:
        """Whether the fibre update takes X = exp(-beta (1/s - 1)) at the end of each
        sub-step (``tolerances.viscous_scheme = "implicit"``) instead of at its start
        ("lagged", the default). The implicit form needs beta < -2, where its residual
        is convex; other beta fall back to the lagged form."""
        return tolerances.get().viscous_scheme == "implicit" and self.beta < -2.0

    def bdf2_start(self, s_n, s_prev, a: float, b: float) -> np.ndarray:
        """The start value s* that turns one backward-Euler update over dt_eff = dt (1 + omega)
        / (1 + 2 omega) into the variable-step BDF2 update over dt (omega = dt / previous
        dt): y* = ((1 + omega)^2 y_n - omega^2 y_(n-1)) / (1 + 2 omega) of the variable the
        update is backward Euler in (w = 1/X with the implicit form, else s), mapped back
        to s. Where y* leaves the variable's range (w collapsing more than (1 + omega)^2 /
        omega^2-fold in a step) the point starts from s_n (backward Euler over dt_eff).
        ``a``, ``b``: the weights of y_n and y_(n-1) (``solver.bdf2_weights``)."""
        s_n = np.asarray(s_n, float)
        s_prev = np.asarray(s_prev, float)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            if self.implicit_x():
                lw = lambda x: self.beta * (1.0 / x - 1.0)             # noqa: E731  log w
                w_star = a * np.exp(np.minimum(lw(s_n), 700.0)) - b * np.exp(np.minimum(lw(s_prev), 700.0))
                den = 1.0 + np.log(np.where(w_star > 0, w_star, 1.0)) / self.beta
                s_star = np.where((w_star > 0) & (den > 0), 1.0 / den, s_n)
            else:
                s_star = a * s_n - b * s_prev
        return np.where(np.isfinite(s_star) & (s_star > 0), s_star, s_n)

    def _residual_parts(self, kin, w, s, s_n, g, dt):
        """Partial derivatives of one sub-step's residual r_i (see :meth:`update`):
        (dr_i/ds_i at frozen g, dr_i/dg, dr_i/dlam_i, dr_i/ds_n,i, dg/ds_i), arrays (..., n).

        lagged:   r_i = s_i (1 + dt K_i E) - s_n,i, X_i at s_n,i (in K_i);
        implicit: r_i = D_i(s_i) + dt E Q_i(s_i), D_i = (1 - exp(beta (1/s_i - 1/s_n,i))) / beta,
                  Q_i = X_i(s_n,i) phi c0 c_fd lam_i <s_i lam_i - 1>^(p-1) / (N nu),
        with E = e^{qg}."""
        K, dK_ds, dK_dlam, dg_ds, E = self._viscous_terms(kin, w, s, s_n, g)
        Ee = E[..., None]
        ok_x = -self.beta * (1.0 / s_n - 1.0) < 700.0
        dlnX = np.where(ok_x, self.beta / s_n**2, 0.0)
        if not self.implicit_x():
            return (1.0 + dt * Ee * (K + s * dK_ds), s * dt * K * Ee * self.q, s * dt * Ee * dK_dlam,
                    s * dt * Ee * K * dlnX - 1.0, dg_ds)
        Q = K / s
        dQ_ds = (dK_ds - Q) / s
        dQ_dlam = dK_dlam / s
        ea = np.exp(self.beta * (1.0 / s - 1.0 / s_n))
        return (ea / s**2 + dt * Ee * dQ_ds, dt * Ee * self.q * Q, dt * Ee * dQ_dlam,
                -ea / s_n**2 + dt * Ee * Q * dlnX, dg_ds)

    def update(self, F, M, w, s_n, dt) -> ViscousUpdate:
        """Implicit update of s over dt at the end-of-step F (MODEL.md §3, Eq. 7, 12).

        Two schemes (``tolerances.viscous_scheme``), both backward Euler at the end-of-step
        F and first order, both with one root per family found by the same nested monotone
        iteration (:meth:`_update`):

        * "implicit": the ODE written for w = 1/X = exp(beta (1/s - 1)) is
          dw/dt = beta e^{qg} T(s), T = phi c0 c_fd lam <s lam - 1>^(p-1) / (N nu): its rate
          has no exponential factor (X cancels), so backward Euler in w, X taken at the end
          of the step, is accurate where X changes by orders of magnitude. Divided by
          -beta w_n it reads r(s) = (1 - exp(beta (1/s - 1/s_n))) / beta + dt e^{qg} X(s_n) T(s)
          = 0, increasing in s, and convex for beta < -2 (the paper's -156): the root is
          unique and lies in [min(s_n, 1/lam), s_n]. For beta >= -2 the lagged form is used.
        * "lagged" (default): s (1 + dt Gamma(s)) = s_n with Gamma's stretch-ratio factor
          X = exp(-beta (1/s - 1)) taken at the start of the step (every campaign made
          before 2026-12-22). With beta = -156, X grows by e every 0.6 % of relaxation and
          its lag is what made the FOM's force error 12 % of its peak at one update per step
          (the implicit form at one update: 3.9 % on the coarse compression relaxation's
          own steps against 14 %, benchmarks/studies/fibre_scheme/fibre_scheme.py).

        The fully implicit equation in s itself (X at the end, backward Euler in s) has up
        to three roots per family for moderate dt (the continued root vanishes in a fold,
        so s(C) jumps and Newton's method has no consistent target); in w it has one.

        The families of a point couple through e^{qg}; in the tangent (implicit function
        theorem) the Jacobian is diagonal plus rank one and is solved by Sherman-Morrison.
        Non-converged points are flagged, never NaN. :meth:`response` splits the step into
        ``tolerances.viscous_substeps`` equal sub-steps at the end-of-step F; ds/dC chains
        through them (the start of each depends on C through the earlier ones). This method
        is one sub-step.
        """
        kin = self.kinematics(F, M, w)
        w = _weights(w)
        s_n = np.broadcast_to(np.asarray(s_n, dtype=float), kin.lam.shape)
        s, converged, iterations = self._update(kin, w, s_n, dt)
        return ViscousUpdate(s, self._ds_dC(kin, w, s, s_n, dt), converged, iterations)

    def _update(self, kin, w, s_n, dt):
        """Solve r_i(s) = 0 of :meth:`update` by nesting two monotone scalar problems.

        For a frozen g each family's equation s_i (1 + dt K_i(s_i) e^{qg}) = s_n,i is
        increasing and convex in s_i alone, so Newton's method started at s_n (where the
        residual is >= 0) converges monotonically to its unique root s_i(g). Every s_i(g)
        decreases with g and the model's g increases with every s_i, so
        phi(g) = g - G(s(g)) is strictly increasing with phi' >= 1: its root is bracketed
        by [G(lo), G(s_n)] and found by safeguarded Newton steps (bisection as fallback).
        """
        tol = tolerances.get()
        shape = kin.J.shape
        converged = np.ones(shape, dtype=bool)
        iterations = 0
        s = s_n.copy()
        if not self._viscous(dt):
            return s, converged, iterations
        flat = lambda a: a.reshape((-1,) + a.shape[len(shape):])  # noqa: E731
        kin_f = _map(kin, flat)
        sn_f = flat(s_n)
        s_f = sn_f.copy()
        conv_f = converged.reshape(-1).copy()
        idx = np.nonzero(np.any(sn_f * kin_f.stretch_fd > 1.0, axis=-1))[0]
        if idx.size:
            kin_a = _take(kin_f, idx)
            sn_a = sn_f[idx]
            lo_a = np.minimum(sn_a, 1.0 / kin_a.stretch_fd)
            g_hi = self._g(kin_a, w, sn_a)
            g_lo = self._g(kin_a, w, lo_a)
            g = g_hi.copy()
            s_a = sn_a.copy()
            ok_a = np.zeros(idx.size, dtype=bool)
            act = np.arange(idx.size)          # points still iterating
            for it in range(tol.viscous_maxiter):
                iterations = it + 1
                ka = _take(kin_a, act)
                sna, ga = sn_a[act], g[act]
                sa, inner_ok = self._families_at_g(ka, w, sna, lo_a[act], ga, dt, s_a[act])
                s_a[act] = sa
                phi_g = ga - self._g(ka, w, sa)
                ok = inner_ok & (np.abs(phi_g) <= tol.viscous_rtol * np.maximum(1.0, np.abs(ga)))
                ok_a[act] = ok
                lo_g = np.where(phi_g < 0.0, ga, g_lo[act])
                hi_g = np.where(phi_g > 0.0, ga, g_hi[act])
                D, u, _, _, dg_ds = self._residual_parts(ka, w, sa, sna, ga, dt)
                dphi = 1.0 + np.sum(dg_ds * u / D, axis=-1)
                g_new = ga - phi_g / dphi
                outside = (g_new <= lo_g) | (g_new >= hi_g)
                g_new = np.where(outside, 0.5 * (lo_g + hi_g), g_new)
                # a bracket collapsed to round-off is converged as far as g can be
                tight = (hi_g - lo_g) <= 4.0 * np.finfo(float).eps * np.maximum(1.0, np.abs(ga))
                ok_a[act] |= inner_ok & tight
                g_lo[act], g_hi[act], g[act] = lo_g, hi_g, g_new
                act = act[~ok_a[act]]
                if act.size == 0:
                    break
            s_f[idx] = s_a
            conv_f[idx] = ok_a
        return s_f.reshape(kin.lam.shape), conv_f.reshape(shape), iterations

    def _families_at_g(self, kin, w, s_n, lo, g, dt, s_prev):
        """Per-family roots of s (1 + dt K(s) e^{qg}) = s_n at frozen g (monotone Newton).

        K(s) = C s <s lam - 1>^{p-1} with C = phi c0 X c_fd lam / (N nu) fixed over the
        step; iterates only on the (point, family) entries not yet converged.
        """
        tol = tolerances.get()
        p = 2.0 * self.c3
        pref = self.phi * self.c0 / (self.N * self.nu)
        X = np.exp(np.minimum(-self.beta * (1.0 / s_n - 1.0), 700.0))
        lam = kin.stretch_fd
        C = (pref * self.c_fd) * X * lam
        aC = (dt * np.exp(self.q * g))[..., None] * C

        implicit, beta = self.implicit_x(), self.beta

        def res(s, lam, aC, s_n):
            b = s * lam - 1.0
            pos = b > 0.0
            bp2 = np.where(pos, np.where(pos, b, 1.0) ** (p - 2.0), 0.0)
            bp1 = np.where(pos, b, 0.0) * bp2
            if implicit:
                # D(s) + dt E Q(s), both increasing and convex in s (beta < -2)
                a = beta * (1.0 / s - 1.0 / s_n)
                r = -np.expm1(a) / beta + aC * bp1
                d = np.exp(a) / s**2 + aC * (p - 1.0) * bp2 * lam
                return r, d
            r = s + aC * s * s * bp1 - s_n
            d = 1.0 + aC * s * (2.0 * bp1 + s * (p - 1.0) * bp2 * lam)
            return r, d

        r_prev, _ = res(s_prev, lam, aC, s_n)
        s = np.where(r_prev >= 0.0, s_prev, s_n).ravel().copy()      # start right of the root
        lam_f, aC_f, sn_f, lo_f = lam.ravel(), aC.ravel(), s_n.ravel(), lo.ravel()
        act = np.nonzero(s * lam_f > 1.0)[0]         # others: K = 0, s = s_n is the root
        s[s * lam_f <= 1.0] = sn_f[s * lam_f <= 1.0]
        done = np.ones(s.size, dtype=bool)
        done[act] = False
        for _ in range(tol.viscous_maxiter):
            if act.size == 0:
                break
            sa = s[act]
            r, d = res(sa, lam_f[act], aC_f[act], sn_f[act])
            # monotone from the right: never step up (at the Macaulay kink, at lo, the
            # residual's derivative jumps and an unguarded step would bounce to s_n)
            s_new = np.clip(sa - r / d, lo_f[act], sa)
            fin = np.abs(s_new - sa) <= tol.viscous_rtol * sn_f[act]
            s[act] = s_new
            done[act[fin]] = True
            act = act[~fin]
        return s.reshape(lam.shape), np.all(done.reshape(lam.shape), axis=-1)

    def _ds_dC(self, kin, w, s, s_n, dt, g=None, h_v=None, ds_n=None):
        """ds/dC (Voigt, (..., n, 6)) of one sub-step's root; ``ds_n``: ds_n/dC of its
        start (None: the committed state, independent of C)."""
        if not self._viscous(dt):
            return np.zeros(kin.lam.shape + (6,)) if ds_n is None else ds_n
        g = self._g(kin, w, s) if g is None else g
        D, u, dr_dlam, dr_ds0, dg_ds = self._residual_parts(kin, w, s, s_n, g, dt)
        h_v = self._h(kin, w, s) if h_v is None else h_v
        # dr_i/dC = dr_i/dlam_i M_i(x)M_i / (2 lam_i) + dr_i/dg h (+ dr_i/ds_n,i ds_n,i/dC)
        dr_dC = (kin.share * dr_dlam / (2.0 * kin.stretch_fd))[..., None] * kin.mm + u[..., None] * h_v[..., None, :]
        if ds_n is not None:
            # r_i depends on the sub-step's start s_n,i (through X_i(s_n,i), and -s_n,i or D_i)
            dr_dC = dr_dC + dr_ds0[..., None] * ds_n
        return -_sherman_morrison(D[..., None], u[..., None], dg_ds[..., None], dr_dC, axis=-2)

    def substeps(self, dt) -> int:
        """Equal sub-steps of the local fibre update over a step dt (``tolerances.viscous_substeps``)."""
        return int(tolerances.get().viscous_substeps) if self._viscous(dt) else 1

    def follows_path(self) -> bool:
        """Whether the fibre sub-steps follow the stretch along the step
        (``tolerances.viscous_stretch = "path"``; :meth:`response` then needs the step's
        start ``F_n``)."""
        return tolerances.get().viscous_stretch == "path"

    def response(self, F, M, w, s_n, dt, s_guess=None, F_n=None, tangent=True, joint_maxiter=None) -> Response:
        """Update s over dt (in ``tolerances.viscous_substeps`` sub-steps, see :meth:`update`),
        then return stresses and the consistent algorithmic tangent.

        Where the sub-steps take the stretch (``tolerances.viscous_stretch``): "end", every
        sub-step at the end-of-step F (more sub-steps then resolve the fibres' relaxation at
        a fixed stretch, not the loading within the step); "path", sub-step k of m at the
        stretch lam_k^2 = lam_n^2 + (k/m) (lam^2 - lam_n^2) of the non-equilibrium branch,
        lam_n from ``F_n`` (the deformation gradient at the step's start), so that the
        fibres relax along the loading (the matrix part and the equilibrium fibres of g stay
        at the end of the step; the tangent takes lam_k's share k/m of d lam^2/dC). Without
        ``F_n`` the sub-steps take the end-of-step stretch.

        ``s_guess`` (same shape as s_n, optional) warm-starts the compiled viscous update;
        the root is unique, so it changes only the number of iterations.

        ``tangent=False``: the compiled path skips the tangents (Cv and A are None; the
        stresses and s are the same numbers); the numpy form always returns them.
        ``joint_maxiter`` (compiled path; None: ``zona_kernel.JOINT_MAXITER``): iterations
        of the joint Newton of each fibre sub-step before the nested scheme (0: nested only).

        Real float input runs through the compiled point loop of
        :mod:`oomech.fom.zona_kernel` (same algorithm, agrees to round-off); complex input
        (complex-step checks), or ``OOMECH_NO_JIT=1``, takes the vectorised numpy form
        :meth:`response_numpy`, the reference."""
        if not (np.iscomplexobj(F) or np.iscomplexobj(s_n)) and zona_kernel.enabled():
            return self._response_compiled(F, M, w, s_n, dt, s_guess, F_n, tangent, joint_maxiter)
        return self.response_numpy(F, M, w, s_n, dt, F_n)

    def _response_compiled(self, F, M, w, s_n, dt, s_guess=None, F_n=None, tangent=True,
                           joint_maxiter=None) -> Response:
        tol = tolerances.get()
        F = np.asarray(F, dtype=float)
        shape = F.shape[:-2]
        M = np.asarray(M, dtype=float)
        nf = M.shape[-2]
        n = int(np.prod(shape, dtype=int))
        Mf = np.broadcast_to(M, shape + (nf, 3)).reshape(n, nf, 3)
        sf = np.broadcast_to(np.asarray(s_n, dtype=float), shape + (nf,)).reshape(n, nf)
        Fn = np.asarray(F_n, dtype=float).reshape(n, 3, 3) if F_n is not None and self.follows_path() else None
        S, P, sigma, Cv, A, s, conv, its = zona_kernel.response(
            self, F.reshape(n, 3, 3), Mf, _weights(w), getattr(w, "paired", False), sf, float(dt),
            tol.viscous_rtol, tol.viscous_maxiter,
            None if s_guess is None else np.broadcast_to(np.asarray(s_guess, dtype=float), shape + (nf,)).reshape(n, nf),
            Fn, tangent, zona_kernel.JOINT_MAXITER if joint_maxiter is None else joint_maxiter)
        return Response(S.reshape(shape + (3, 3)), P.reshape(shape + (3, 3)), sigma.reshape(shape + (3, 3)),
                        None if Cv is None else Cv.reshape(shape + (6, 6)),
                        None if A is None else A.reshape(shape + (3, 3, 3, 3)), s.reshape(shape + (nf,)),
                        conv.reshape(shape), int(its.max(initial=0)))

    def response_numpy(self, F, M, w, s_n, dt, F_n=None) -> Response:
        """:meth:`response` as vectorised numpy (the reference form)."""
        kin = self.kinematics(F, M, w)
        path = F_n is not None and self.follows_path()
        lam2_n = self.kinematics(np.broadcast_to(F_n, np.shape(F)), M, w).lam ** 2 if path else None
        w = _weights(w)
        s_n = np.broadcast_to(np.asarray(s_n, dtype=float), kin.lam.shape)
        m = self.substeps(dt)
        h = dt / m
        s, ds_dC = s_n, None
        converged, iterations = np.ones(kin.J.shape, dtype=bool), 0
        for k in range(m):
            kin_k = kin.on_path(lam2_n, (k + 1) / m) if path else kin
            s_k, ok, its = self._update(kin_k, w, s, h)
            converged &= ok
            iterations = max(iterations, its)
            if self._viscous(dt):
                ds_dC = self._ds_dC(kin_k, w, s_k, s, h, ds_n=ds_dC)
            s = s_k
        S_v, h_v, g, E, dU, d2U = self._second_piola(kin, w, s)
        Cv = self._material_tangent(kin, w, s, h_v, E, dU, d2U)
        if self._viscous(dt):
            p = 2.0 * self.c3
            lam = kin.lam
            b = s * lam - 1.0
            bp1, bp2 = _mpow(b, p - 1.0), _mpow(b, p - 2.0)
            dg_ds = 2.0 * self.c_fd * w * bp1 * lam
            domega_ds = self.c_fd * (bp1 + s * (p - 1.0) * bp2 * lam) / lam
            dS_ds = (self.phi * self.c0 * E)[..., None, None] * (
                self.q * dg_ds[..., None] * h_v[..., None, :] + (w * domega_ds)[..., None] * kin.mm)
            Cv = Cv + 2.0 * np.einsum("...na,...nb->...ab", dS_ds, ds_dC)
        S = T.from_voigt(S_v)
        P = F @ S
        sigma = P @ np.swapaxes(F, -1, -2) / kin.J[..., None, None]
        A = T.first_piola_tangent(F, S, Cv)
        return Response(S, P, sigma, Cv, A, s, converged, iterations)


@dataclasses.dataclass(frozen=True)
class MullinsDamage:
    """Mullins-type softening of the zona matrix (a candidate effect).

    P = (1 - d) P_0 with d = d_max (1 - exp(-Psi_max / Psi_d)), Psi_max the largest value
    so far (committed on converged steps) of the driving energy Psi_e, the matrix energy
    without the non-equilibrium fibres (a function of F alone, so the tangent stays
    consistent). Below the previous maximum d is frozen (the second cycle is softer
    there); while loading beyond it the tangent gains -d'(Psi_e) P_0 (x) dPsi_e/dF.
    """
    d_max: float
    psi_d: float        # MPa (energy per volume)

    def apply(self, psi, psi_max_n, P, A=None, P_drive=None):
        loading = psi > psi_max_n
        m = np.where(loading, psi, psi_max_n)
        d = self.d_max * (1.0 - np.exp(-m / self.psi_d))
        Pd = (1.0 - d)[..., None, None] * P
        if A is None:
            return Pd, None, m
        dd = np.where(loading, self.d_max / self.psi_d * np.exp(-m / self.psi_d), 0.0)
        Ad = (1.0 - d)[..., None, None, None, None] * A \
            - dd[..., None, None, None, None] * P[..., :, :, None, None] * P_drive[..., None, None, :, :]
        return Pd, Ad, m


def damage_from_params(p):
    d = float(p.get("damage_max", 0.0))
    return MullinsDamage(d, float(p.get("damage_energy", 1e-3))) if d > 0.0 else None


def _map(kin, f):
    """``kin`` with ``f`` applied to its arrays (``lam_fd`` where set)."""
    return kin._replace(**{k: f(v) for k, v in kin._asdict().items() if isinstance(v, np.ndarray)})


def _take(kin, idx):
    return _map(kin, lambda a: a[idx])


def _weights(w):
    """Accept a FibreFamilies or a plain weight array."""
    return getattr(w, "weights", w)


def _sherman_morrison(D, u, v, y, axis=-1):
    """Solve (diag(D) + u v^T) x = y along ``axis`` (the family axis)."""
    Dinv_y = y / D
    Dinv_u = u / D
    num = np.sum(v * Dinv_y, axis=axis, keepdims=True)
    den = 1.0 + np.sum(v * Dinv_u, axis=axis, keepdims=True)
    return Dinv_y - Dinv_u * (num / den)


def zona_pellucida(phi_s_ref, q, c0, c1, c2, c3, c_f, c_fd, nu, beta, N, c_U=None, xi_U=0.05) -> ZonaPellucida:
    """Factory capturing the ZP material data (solver units)."""
    return ZonaPellucida(float(phi_s_ref), float(q), float(c0), float(c1), float(c2), float(c3),
                         float(c_f), float(c_fd), float(nu), float(beta), int(N),
                         float(c0 if c_U is None else c_U), float(xi_U))


def from_params(p) -> ZonaPellucida:
    """From a solver-unit parameter dict (``Parameters.solver()``)."""
    return zona_pellucida(p["phi_s_ref"], p["q"], p["c0"], p["c1"], p["c2"], p["c3"], p["c_f"],
                          p["c_fd"], p["nu"], p["beta"], p["N"], p["c_U"], p["xi_U"])
