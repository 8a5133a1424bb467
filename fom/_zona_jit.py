"""numba-compiled point loop of the ZP response; imported only by ``zona_kernel``
(numba is imported here, at first use of the compiled path). Compiled code is cached on
disk next to this file."""
import math

import numpy as np
from numba import njit as _njit

from oomech.fom._jit_tensors import cofactor_scaled, det3

#: numpy's error model: a division by zero gives inf or nan instead of raising, so that an
#: extreme trial point reaches Newton as a non-finite residual (a failed step, cut and
#: retried) rather than as an exception out of the point loop
njit = _njit(cache=True, nogil=True, error_model="numpy")


@njit
def pow3(b, p):
    """<b>^(p-2), <b>^(p-1), <b>^p with one pow call (zero for b <= 0)."""
    if b > 0.0:
        e2 = b ** (p - 2.0)
        e1 = b * e2
        return e2, e1, b * e1
    return 0.0, 0.0, 0.0


@njit
def families_at_g(lam, s_n, X, lo, g, dt, s_prev, pw2, pw1, s_out, pref, c_fd, q, p, rtol, maxiter,
                  implicit, beta):
    """Per-family monotone Newton at frozen g (``ZonaPellucida._families_at_g``);
    pw2, pw1 hold <s_prev lam - 1>^(p-2), ^(p-1) (``pow3``), so that the powers at the
    start are not computed twice. ``implicit``: X at the end of the sub-step."""
    ok_all = True
    Eg = dt * np.exp(q * g)
    for i in range(lam.shape[0]):
        aC = Eg * (pref * c_fd) * X[i] * lam[i]
        # start right of the root
        s = s_prev[i]
        known = True                       # pw2[i], pw1[i] are the powers at s
        bp1 = pw1[i]
        if implicit:
            r = -math.expm1(beta * (1.0 / s - 1.0 / s_n[i])) / beta + aC * bp1
        else:
            r = s + aC * s * s * bp1 - s_n[i]
        if not (r >= 0.0):
            s = s_n[i]
            known = False
        if s * lam[i] <= 1.0:
            s_out[i] = s_n[i]
            continue
        done = False
        for _ in range(maxiter):
            b = s * lam[i] - 1.0
            if known:
                bp2 = pw2[i]
                bp1 = pw1[i]
                known = False
            elif b > 0.0:
                bp2 = b ** (p - 2.0)
                bp1 = b * bp2
            else:
                bp2 = 0.0
                bp1 = 0.0
            if implicit:
                a = beta * (1.0 / s - 1.0 / s_n[i])
                r = -math.expm1(a) / beta + aC * bp1
                d = math.exp(a) / (s * s) + aC * (p - 1.0) * bp2 * lam[i]
            else:
                r = s + aC * s * s * bp1 - s_n[i]
                d = 1.0 + aC * s * (2.0 * bp1 + s * (p - 1.0) * bp2 * lam[i])
            s_new = s - r / d
            if s_new < lo[i]:
                s_new = lo[i]
            if s_new > s:
                s_new = s
            if s_new != s_new:
                # NaN: exp overflowed at an extreme trial point (a fibre stretched several
                # times); no iteration recovers from it, so stop here, unconverged
                s = s_new
                break
            fin = abs(s_new - s) <= rtol * s_n[i]
            s = s_new
            if fin:
                done = True
                break
        s_out[i] = s
        ok_all = ok_all and done
    return ok_all


@njit
def residual_parts(implicit, s, s0, lam, X, bp1, bp2, E, hs, pref, c_fd, q, p, beta):
    """(dr/ds at frozen g, dr/dg, dr/dlam, dr/ds0) of one family's sub-step residual
    (``ZonaPellucida._residual_parts``)."""
    dlnX = beta / (s0 * s0) if -beta * (1.0 / s0 - 1.0) < 700.0 else 0.0
    if implicit:
        Q = pref * X * c_fd * lam * bp1
        dQ_ds = pref * X * c_fd * lam * lam * (p - 1.0) * bp2
        dQ_dl = pref * X * c_fd * (bp1 + (p - 1.0) * bp2 * s * lam)
        ea = math.exp(beta * (1.0 / s - 1.0 / s0))
        return (ea / (s * s) + hs * E * dQ_ds, hs * E * q * Q, hs * E * dQ_dl,
                -ea / (s0 * s0) + hs * E * Q * dlnX)
    K = pref * X * c_fd * s * lam * bp1
    dK_ds = pref * X * c_fd * lam * (bp1 + s * (p - 1.0) * bp2 * lam)
    dK_dl = pref * X * c_fd * s * (bp1 + (p - 1.0) * bp2 * s * lam)
    return (1.0 + hs * E * (K + s * dK_ds), s * hs * K * E * q, s * hs * E * dK_dl,
            s * hs * E * K * dlnX - 1.0)


@njit
def powers_at(lam, s, p, pw2, pw1, pw0):
    """pw2, pw1, pw0 = <s_i lam_i - 1>^(p-2), ^(p-1), ^p (``pow3``) for every family."""
    for i in range(lam.shape[0]):
        pw2[i], pw1[i], pw0[i] = pow3(s[i] * lam[i] - 1.0, p)


@njit
def g_fd_of(pw0, w, c3, c_fd):
    """``g_fd`` from the powers ``pw0`` (same sum, same order)."""
    acc = 0.0
    for i in range(pw0.shape[0]):
        acc += w[i] * pw0[i]
    return c_fd / c3 * acc


@njit
def _joint_substep(lam, s0, X, lo, s, s_try, rr, DD, uu, g_lo, g_hi, g0, hs, w, c3, c_fd, pref, q, p, rtol,
                   pw2, pw1, pw0, implicit, beta, joint_maxiter):
    """Newton on the sub-step's coupled system (every family's residual r_i(s_i, g) and
    phi = g - g0 - g_fd(s)) at once, from the s and powers held on entry; each update is
    the exact solve of the bordered system (diagonal in s, one row and column for g) and
    is kept inside the nested scheme's safe region (lo_i <= s_i <= s0_i, g in [g_lo, g_hi]).
    Converged when every change is below rtol (s relative to s0, g relative to max(1, |g|));
    then s and the powers are at the root. Returns (converged, iterations); on False the
    caller restarts with the nested scheme."""
    nf = lam.shape[0]
    g = min(max(g0 + g_fd_of(pw0, w, c3, c_fd), g_lo), g_hi)
    for it in range(joint_maxiter):
        Eg = hs * np.exp(q * g)
        phi = g - (g0 + g_fd_of(pw0, w, c3, c_fd))
        num = -phi
        den = 1.0
        for i in range(nf):
            if lo[i] == s0[i]:                       # no flow: s_i stays at s0_i
                rr[i] = 0.0
                DD[i] = 1.0
                uu[i] = 0.0
                continue
            aC = Eg * (pref * c_fd) * X[i] * lam[i]
            bp1, bp2 = pw1[i], pw2[i]
            if implicit:
                em1 = math.expm1(beta * (1.0 / s[i] - 1.0 / s0[i]))
                rr[i] = -em1 / beta + aC * bp1
                DD[i] = (em1 + 1.0) / (s[i] * s[i]) + aC * (p - 1.0) * bp2 * lam[i]
                uu[i] = q * aC * bp1
            else:
                rr[i] = s[i] + aC * s[i] * s[i] * bp1 - s0[i]
                DD[i] = 1.0 + aC * s[i] * (2.0 * bp1 + s[i] * (p - 1.0) * bp2 * lam[i])
                uu[i] = q * aC * s[i] * s[i] * bp1
            if not (0.0 < DD[i] < math.inf and math.isfinite(rr[i])):
                # e.g. exp(a) underflowed where the family sits at its collapse bound
                # (<s lam - 1> = 0): no Newton step; the nested scheme takes over
                return False, it + 1
            dg = 2.0 * c_fd * w[i] * bp1 * lam[i]          # -d phi / d s_i
            num -= dg * rr[i] / DD[i]
            den += dg * uu[i] / DD[i]
        dgam = num / den
        g_new = min(max(g + dgam, g_lo), g_hi)
        small = abs(g_new - g) <= rtol * max(1.0, abs(g))
        for i in range(nf):
            if lo[i] == s0[i]:
                s_try[i] = s0[i]
                continue
            v = s[i] - (rr[i] + uu[i] * dgam) / DD[i]
            v = min(max(v, lo[i]), s0[i])
            small = small and abs(v - s[i]) <= rtol * s0[i]
            s_try[i] = v
        g = g_new
        for i in range(nf):
            s[i] = s_try[i]
        powers_at(lam, s, p, pw2, pw1, pw0)
        if small:
            return True, it + 1
    return False, joint_maxiter


@njit
def _solve_substep(lam, s0, X, lo, s, s_try, s_guess, use_guess, g0, hs, w, c3, c_fd, pref, q, p, rtol, maxiter,
                   pw2, pw1, pw0, implicit, beta, rr, DD, uu, joint_maxiter):
    """One backward-Euler sub-step of the fibre variables from s0 over hs, X = X(s0); s
    holds the start on entry and the root on return, and pw2, pw1, pw0 (``powers_at``)
    hold the powers at s0 on entry and at the root on return. The joint Newton
    (``_joint_substep``, at most ``joint_maxiter`` iterations) first; where it does not
    converge, the nested monotone scheme of ``ZonaPellucida._update`` from the start again.
    rr, DD, uu are scratch. Returns (converged, iterations)."""
    nf = lam.shape[0]
    ok = False
    its = 0
    for i in range(nf):
        lo[i] = min(s0[i], 1.0 / lam[i])
    g_hi = g0 + g_fd_of(pw0, w, c3, c_fd)
    acc = 0.0
    for i in range(nf):
        acc += w[i] * (pw0[i] if lo[i] == s0[i] else pow3(lo[i] * lam[i] - 1.0, p)[2])
    g_lo = g0 + c_fd / c3 * acc
    if use_guess:
        for i in range(nf):
            s[i] = min(max(s_guess[i], lo[i]), s0[i])
        powers_at(lam, s, p, pw2, pw1, pw0)
    ok, its = _joint_substep(lam, s0, X, lo, s, s_try, rr, DD, uu, g_lo, g_hi, g0, hs, w, c3, c_fd, pref, q, p,
                             rtol, pw2, pw1, pw0, implicit, beta, joint_maxiter)
    if ok:
        return ok, its
    joint_its = its
    for i in range(nf):                              # the nested scheme, from the start again
        s[i] = s0[i]
    powers_at(lam, s, p, pw2, pw1, pw0)
    ok = False
    g = g_hi
    if use_guess:
        # warm start (e.g. the previous Newton iterate): any g in the bracket
        # and any s right of the root are valid starts of the safeguarded scheme
        for i in range(nf):
            s[i] = min(max(s_guess[i], lo[i]), s0[i])
        powers_at(lam, s, p, pw2, pw1, pw0)
        g = min(max(g0 + g_fd_of(pw0, w, c3, c_fd), g_lo), g_hi)
    for it in range(maxiter):
        its = it + 1
        inner_ok = families_at_g(lam, s0, X, lo, g, hs, s, pw2, pw1, s_try, pref, c_fd, q, p,
                                 rtol, maxiter, implicit, beta)
        for i in range(nf):
            s[i] = s_try[i]
        powers_at(lam, s, p, pw2, pw1, pw0)
        phi_g = g - (g0 + g_fd_of(pw0, w, c3, c_fd))
        if phi_g != phi_g:                           # NaN (see families_at_g): unconverged, at once
            ok = False
            break
        ok = inner_ok and abs(phi_g) <= rtol * max(1.0, abs(g))
        lo_g = g if phi_g < 0.0 else g_lo
        hi_g = g if phi_g > 0.0 else g_hi
        E = np.exp(q * g)
        dphi = 1.0
        for i in range(nf):
            bp2, bp1 = pw2[i], pw1[i]
            D, u, _, _ = residual_parts(implicit, s[i], s0[i], lam[i], X[i], bp1, bp2, E, hs, pref, c_fd, q, p, beta)
            dg = 2.0 * c_fd * w[i] * bp1 * lam[i]
            dphi += dg * u / D
        g_new = g - phi_g / dphi
        if g_new <= lo_g or g_new >= hi_g:
            g_new = 0.5 * (lo_g + hi_g)
        tight = (hi_g - lo_g) <= 4.0 * 2.220446049250313e-16 * max(1.0, abs(g))
        ok = ok or (inner_ok and tight)
        g_lo, g_hi, g = lo_g, hi_g, g_new
        if ok:
            break
    return ok, joint_its + its


@njit
def _chain_substep(lam, mm, s, s0, X, ds, hs, g0, w, c1, c3, c_f, c_fd, Jm, Ci, VI, VJ, eye_v, ap1,
                   pref, q, p, beta, first, h, Dv, uv, vv, rhs, pw2, pw1, pw0, implicit, share, lam_end):
    """ds/dC after a sub-step from s0 to s (``ZonaPellucida._ds_dC``): the implicit
    function theorem on r_i = s_i (1 + hs K_i E) - s0_i, whose start s0 depends on C
    through the earlier sub-steps (ds holds ds0/dC on entry, ds/dC on return). ``lam`` is
    the sub-step's fibre stretch of the non-equilibrium branch, ``lam_end`` the step's:
    along the path lam^2 = lam_n^2 + share (lam_end^2 - lam_n^2), so d lam^2/dC = share M(x)M.
    h, Dv, uv, vv, rhs are scratch; pw2, pw1, pw0 are the powers at s (``powers_at``)."""
    nf = lam.shape[0]
    E = np.exp(q * (g0 + g_fd_of(pw0, w, c3, c_fd)))
    for a in range(6):
        h[a] = c1 * (eye_v[a] - Jm * Ci[VI[a], VJ[a]])
    for i in range(nf):
        om = c_f * ap1[i] / lam_end[i] + share * c_fd * s[i] * pw1[i] / lam[i]
        for a in range(6):
            h[a] += w[i] * om * mm[i, a]
    num_den = 0.0
    for i in range(nf):
        bp2, bp1 = pw2[i], pw1[i]
        D, u, dr_dl, dr_ds0 = residual_parts(implicit, s[i], s0[i], lam[i], X[i], bp1, bp2, E, hs, pref, c_fd,
                                             q, p, beta)
        vv[i] = 2.0 * c_fd * w[i] * bp1 * lam[i]
        Dv[i] = D
        uv[i] = u
        c_l = share * dr_dl / (2.0 * lam[i])
        c_s = 0.0 if first else dr_ds0
        for a in range(6):
            rhs[i, a] = c_l * mm[i, a] + uv[i] * h[a] + c_s * ds[i, a]      # dr_i/dC
        num_den += vv[i] * uv[i] / Dv[i]
    den = 1.0 + num_den
    for a in range(6):
        num = 0.0
        for i in range(nf):
            num += vv[i] * rhs[i, a] / Dv[i]
        for i in range(nf):
            ds[i, a] = -(rhs[i, a] / Dv[i] - uv[i] / Dv[i] * (num / den))


@njit
def kernel(F, M, w, paired, s_n, s_guess, use_guess, dt, n_sub, viscous, implicit, mat, rtol, maxiter, VI, VJ, FULL,
           S_out, P_out, sig_out, Cv_out, A_out, s_out, conv_out, it_out, F_n, path, tangent, joint_maxiter):
    """The ZP response at each point (see ``zona_kernel.response``); without ``tangent``
    the stresses and fibre variables only (Cv_out and A_out are not written).
    ``joint_maxiter``: iterations of the joint Newton of each fibre sub-step before the
    nested scheme takes over (0: the nested scheme alone)."""
    phi, q, c0, c1, c2, c3, c_f, c_fd, nu, beta, N, c_U, xi_U = (
        mat[0], mat[1], mat[2], mat[3], mat[4], mat[5], mat[6], mat[7], mat[8], mat[9],
        mat[10], mat[11], mat[12])
    p = 2.0 * c3
    pref = phi * c0 / (N * nu)
    nf = w.shape[0]
    C = np.empty((3, 3))
    Ci = np.empty((3, 3))
    lam = np.empty(nf)
    mm = np.empty((nf, 6))
    lo = np.empty(nf)
    s = np.empty(nf)
    s_try = np.empty(nf)
    s0 = np.empty(nf)
    h = np.empty(6)
    ci = np.empty(6)
    eye_v = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    Cv = np.empty((6, 6))
    codot = np.empty((6, 6))
    Sm = np.empty((3, 3))
    ds = np.empty((nf, 6))
    dS = np.empty((nf, 6))
    Dv = np.empty(nf)
    uv = np.empty(nf)
    vv = np.empty(nf)
    X = np.empty(nf)
    ap1 = np.empty(nf)
    ap2 = np.empty(nf)
    Fc = np.empty((3, 3, 3, 3))
    pw2 = np.empty(nf)
    pw1 = np.empty(nf)
    pw0 = np.empty(nf)
    G4 = np.empty((3, 3, 3, 3))
    lamk = np.empty(nf)
    lam2n = np.empty(nf)
    Cn = np.empty((3, 3))
    rr = np.empty(nf)
    DD = np.empty(nf)
    uu = np.empty(nf)
    for pt in range(F.shape[0]):
        Fp = F[pt]
        # ---- kinematics
        for a in range(3):
            for b in range(3):
                C[a, b] = Fp[0, a] * Fp[0, b] + Fp[1, a] * Fp[1, b] + Fp[2, a] * Fp[2, b]
        J = det3(Fp)
        cofactor_scaled(C, 1.0 / det3(C), Ci)       # C^{-1} (C symmetric)
        I1 = C[0, 0] + C[1, 1] + C[2, 2]
        any_active = False
        for i in range(nf):
            acc = 0.0
            for a in range(3):
                for b in range(3):
                    acc += M[pt, i, a] * C[a, b] * M[pt, i, b]
            lam[i] = np.sqrt(acc)
            for a in range(6):
                mm[i, a] = M[pt, i, VI[a]] * M[pt, i, VJ[a]]
            if paired:
                mm[i, 4] = 0.0
                mm[i, 5] = 0.0
            s[i] = s_n[pt, i]
            if s_n[pt, i] * lam[i] > 1.0:
                any_active = True
        if path:
            # the stretch at the step's start (the fd branch's path is linear in lam^2;
            # its largest value is at one end)
            Fq = F_n[pt]
            for a in range(3):
                for b in range(3):
                    Cn[a, b] = Fq[0, a] * Fq[0, b] + Fq[1, a] * Fq[1, b] + Fq[2, a] * Fq[2, b]
            for i in range(nf):
                acc = 0.0
                for a in range(3):
                    for b in range(3):
                        acc += M[pt, i, a] * Cn[a, b] * M[pt, i, b]
                lam2n[i] = acc
                if s_n[pt, i] * s_n[pt, i] * acc > 1.0:
                    any_active = True
        # fixed over the point: <lam - 1> powers, g without fd
        Jm = J ** (-2.0 * c2)
        g0 = c1 * ((I1 - 3.0) + (Jm - 1.0) / c2)
        gf = 0.0
        for i in range(nf):
            e2, e1, e0 = pow3(lam[i] - 1.0, p)
            ap2[i] = e2
            ap1[i] = e1
            gf += w[i] * e0
        g0 += c_f / c3 * gf
        # ---- viscous update (``ZonaPellucida._update``) in m sub-steps of length hs,
        # with ds/dC chained through them (``ZonaPellucida._ds_dC``)
        ok = True
        its = 0
        for i in range(nf):
            s[i] = s_n[pt, i]
            for a in range(6):
                ds[i, a] = 0.0
        powers_at(lam, s, p, pw2, pw1, pw0)      # kept equal to the powers at s from here on
        if viscous and any_active:
            hs = dt / n_sub
            for k in range(n_sub):
                share = (k + 1.0) / n_sub if path else 1.0
                for i in range(nf):
                    s0[i] = s[i]
                    X[i] = np.exp(min(-beta * (1.0 / s0[i] - 1.0), 700.0))
                    lamk[i] = lam[i] if k == n_sub - 1 or not path else \
                        math.sqrt(lam2n[i] + share * (lam[i] * lam[i] - lam2n[i]))
                if path:
                    powers_at(lamk, s, p, pw2, pw1, pw0)
                ok_k, its_k = _solve_substep(lamk, s0, X, lo, s, s_try, s_guess[pt], use_guess and k == n_sub - 1,
                                             g0, hs, w, c3, c_fd, pref, q, p, rtol, maxiter, pw2, pw1, pw0,
                                             implicit, beta, rr, DD, uu, joint_maxiter)
                ok = ok and ok_k
                its = max(its, its_k)
                if not tangent:
                    continue
                _chain_substep(lamk, mm, s, s0, X, ds, hs, g0, w, c1, c3, c_f, c_fd, Jm, Ci, VI, VJ, eye_v,
                               ap1, pref, q, p, beta, k == 0, h, Dv, uv, vv, dS, pw2, pw1, pw0, implicit, share,
                               lam)
        conv_out[pt] = ok
        it_out[pt] = its
        for i in range(nf):
            s_out[pt, i] = s[i]
        # ---- stresses (``_second_piola``)
        for i in range(nf):
            uv[i] = pw2[i]             # <s lam - 1>^(p-2), reused below
            vv[i] = pw1[i]             # <s lam - 1>^(p-1)
        g = g0 + g_fd_of(pw0, w, c3, c_fd)
        E = np.exp(q * g)
        for a in range(6):
            ci[a] = Ci[VI[a], VJ[a]]
            h[a] = c1 * (eye_v[a] - Jm * ci[a])
        for i in range(nf):
            A_i = c_f * ap1[i] + c_fd * s[i] * vv[i]
            om = A_i / lam[i]
            for a in range(6):
                h[a] += w[i] * om * mm[i, a]
        # barrier U(J)
        scale = 1.0 / ((1.0 - phi) * xi_U)
        t = (J - phi) * scale
        dU = 0.0
        d2U = 0.0
        if t < 1.0:
            am = 1.0 - t
            dU = c_U * (-3.0 * am * am / t - am ** 3 / (t * t)) * scale
            d2U = c_U * (6.0 * am / t + 6.0 * am * am / (t * t) + 2.0 * am ** 3 / t ** 3) * scale * scale
        Sv0 = phi * c0 * E
        Sv1 = phi * J * dU
        # ---- S, P, sigma
        for a in range(3):
            for b in range(3):
                v = FULL[a, b]
                Sm[a, b] = Sv0 * h[v] + Sv1 * ci[v]
        for i in range(3):
            for jj in range(3):
                acc = 0.0
                for k in range(3):
                    acc += Fp[i, k] * Sm[k, jj]
                P_out[pt, i, jj] = acc
                S_out[pt, i, jj] = Sm[i, jj]
        for i in range(3):
            for jj in range(3):
                acc = 0.0
                for k in range(3):
                    acc += P_out[pt, i, k] * Fp[jj, k]
                sig_out[pt, i, jj] = acc / J
        if not tangent:
            continue
        # ---- material tangent (``_material_tangent``)
        for a in range(6):
            for b in range(6):
                I, Jj, K_, L = VI[a], VJ[a], VI[b], VJ[b]
                codot[a, b] = 0.5 * (Ci[I, K_] * Ci[Jj, L] + Ci[I, L] * Ci[Jj, K_])
        for a in range(6):
            for b in range(6):
                cc = ci[a] * ci[b]
                Hab = c1 * Jm * (2.0 * c2 * cc + 2.0 * codot[a, b])
                Cv[a, b] = Hab
        for i in range(nf):
            A_i = c_f * ap1[i] + c_fd * s[i] * vv[i]
            dA = (p - 1.0) * (c_f * ap2[i] + c_fd * s[i] * s[i] * uv[i])
            dom = dA / lam[i] - A_i / (lam[i] * lam[i])
            f = w[i] * dom / lam[i]
            for a in range(6):
                for b in range(6):
                    Cv[a, b] += f * mm[i, a] * mm[i, b]
        for a in range(6):
            for b in range(6):
                Cv[a, b] = Sv0 * (2.0 * q * h[a] * h[b] + Cv[a, b]) \
                    + phi * (d2U * J + dU) * J * ci[a] * ci[b] - 2.0 * phi * dU * J * codot[a, b]
        # ---- algorithmic tangent of the viscous update: 2 dS/ds . ds/dC
        if viscous:
            for i in range(nf):
                bp2 = uv[i]
                bp1 = vv[i]
                dg = 2.0 * c_fd * w[i] * bp1 * lam[i]
                dom_ds = c_fd * (bp1 + s[i] * (p - 1.0) * bp2 * lam[i]) / lam[i]
                for a in range(6):
                    dS[i, a] = Sv0 * (q * dg * h[a] + w[i] * dom_ds * mm[i, a])
            for a in range(6):
                for b in range(6):
                    acc = 0.0
                    for i in range(nf):
                        acc += dS[i, a] * ds[i, b]
                    Cv[a, b] += 2.0 * acc
        # ---- A
        for a in range(6):
            for b in range(6):
                Cv_out[pt, a, b] = Cv[a, b]
        for I in range(3):
            for Jj in range(3):
                for K_ in range(3):
                    for L in range(3):
                        Fc[I, Jj, K_, L] = Cv[FULL[I, Jj], FULL[K_, L]]
        for i in range(3):
            for Jj in range(3):
                for K_ in range(3):
                    for L in range(3):
                        G4[i, Jj, K_, L] = Fp[i, 0] * Fc[0, Jj, K_, L] + Fp[i, 1] * Fc[1, Jj, K_, L] \
                            + Fp[i, 2] * Fc[2, Jj, K_, L]
        for i in range(3):
            for Jj in range(3):
                for k in range(3):
                    for L in range(3):
                        acc = Fp[k, 0] * G4[i, Jj, 0, L] + Fp[k, 1] * G4[i, Jj, 1, L] + Fp[k, 2] * G4[i, Jj, 2, L]
                        if i == k:
                            acc += Sm[L, Jj]
                        A_out[pt, i, Jj, k, L] = acc
