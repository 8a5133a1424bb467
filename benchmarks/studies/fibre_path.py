"""Study (2026-12-23): do fibre sub-steps along the loading path remove the ramp's time error?

Question: the fibre update's sub-steps all take the stretch at the end of the step,
lambda_(n+1), so more sub-steps do not follow the loading within a step. Is that the
first-order ramp error seen at the soft large corner and the slow corner's cycle
(docs/studies/2026-12-23-time-error-at-the-soft-corner.md)?

Prototype, not product code: the compiled ZP point loop (oomech/fom/_zona_jit.py) is read
and changed in memory by the edits below (sub-step k of m takes lambda_k^2 = lambda_n^2 +
(k/m) (lambda_(n+1)^2 - lambda_n^2), with its share k/m of d lambda / dC in the chained
tangent; the matrix part of g stays at the step's end), and the FOM evaluation is patched
to pass lambda_n^2 from the step's start. Variants on the graded mesh with the candidate
integration of issue 45, scored against the committed references.

    python benchmarks/studies/fibre_path.py --out benchmarks/studies/fibre_path.json
"""
from __future__ import annotations

import argparse
import datetime
import importlib.util
import os
import platform
import subprocess
import sys
import types
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import fom_convergence as fc                                  # noqa: E402

#: (old, new) source edits of the point loop
EDITS = [
    ("njit = _njit(cache=True, nogil=True)", "njit = _njit(cache=False, nogil=True)"),
    ("pref, q, p, beta, first, h, Dv, uv, vv, rhs, pw2, pw1, pw0, implicit):",
     "pref, q, p, beta, first, h, Dv, uv, vv, rhs, pw2, pw1, pw0, implicit, af, lam_end):"),
    ("        om = (c_f * ap1[i] + c_fd * s[i] * pw1[i]) / lam[i]",
     "        om = c_f * ap1[i] / lam_end[i] + af * c_fd * s[i] * pw1[i] / lam[i]"),
    ("        c_l = dr_dl / (2.0 * lam[i])", "        c_l = af * dr_dl / (2.0 * lam[i])"),
    ("S_out, P_out, sig_out, Cv_out, A_out, s_out, conv_out, it_out):",
     "S_out, P_out, sig_out, Cv_out, A_out, s_out, conv_out, it_out, lam2_n, path):"),
    ("    G4 = np.empty((3, 3, 3, 3))\n", "    G4 = np.empty((3, 3, 3, 3))\n    lamk = np.empty(nf)\n"),
    ("""                for i in range(nf):
                    s0[i] = s[i]
                    X[i] = np.exp(min(-beta * (1.0 / s0[i] - 1.0), 700.0))
                ok_k, its_k = _solve_substep(lam, s0,""",
     """                af = (k + 1.0) / n_sub if path else 1.0
                for i in range(nf):
                    s0[i] = s[i]
                    X[i] = np.exp(min(-beta * (1.0 / s0[i] - 1.0), 700.0))
                    lamk[i] = np.sqrt(lam2_n[pt, i] + af * (lam[i] * lam[i] - lam2_n[pt, i])) if path else lam[i]
                powers_at(lamk, s, p, pw2, pw1, pw0)
                ok_k, its_k = _solve_substep(lamk, s0,"""),
    ("                _chain_substep(lam, mm, s, s0, X, ds, hs, g0, w, c1, c3, c_f, c_fd, Jm, Ci, VI, VJ, eye_v,\n"
     "                               ap1, pref, q, p, beta, k == 0, h, Dv, uv, vv, dS, pw2, pw1, pw0, implicit)",
     "                _chain_substep(lamk, mm, s, s0, X, ds, hs, g0, w, c1, c3, c_f, c_fd, Jm, Ci, VI, VJ, eye_v,\n"
     "                               ap1, pref, q, p, beta, k == 0, h, Dv, uv, vv, dS, pw2, pw1, pw0, implicit, af, lam)"),
]

CANDIDATE = dict(fc.SETTINGS["implicit2-ramp0.005-tol0.5-graded"][1])
#: name -> (point, case:protocol, fibre sub-steps along the path?, solver changes)
VARIANTS = {
    "soft large corner, end-of-step stretch (the candidate)": ("fast_soft_large", "compression:relaxation", False, {}),
    "soft large corner, along the path, 2 sub-steps": ("fast_soft_large", "compression:relaxation", True, {}),
    "soft large corner, along the path, 4 sub-steps": ("fast_soft_large", "compression:relaxation", True,
                                                       {"viscous_substeps": 4}),
    "soft large corner, along the path, 2 sub-steps, ramp steps delta 0.0025": (
        "fast_soft_large", "compression:relaxation", True, {"max_delta_step": 0.0025}),
    "slow corner cycle, end-of-step stretch (the candidate)": ("slow", "compression:cyclic", False, {}),
    "slow corner cycle, along the path, 2 sub-steps": ("slow", "compression:cyclic", True, {}),
    "Table 1 compression relaxation, along the path, 2 sub-steps": ("table1", "compression:relaxation", True, {}),
    "fast corner indentation relaxation, along the path, 2 sub-steps": ("fast", "indentation:relaxation", True, {}),
    "Table 1 indentation cycle, along the path, 2 sub-steps": ("table1", "indentation:cyclic", True, {}),
    "slow corner compression relaxation, along the path, 2 sub-steps": ("slow", "compression:relaxation", True, {}),
}


def _prototype():
    spec = importlib.util.find_spec("oomech.fom._zona_jit")
    src = Path(spec.origin).read_text()
    for old, new in EDITS:
        if src.count(old) != 1:
            raise RuntimeError(f"edit does not apply to {spec.origin}: {old[:60]!r}")
        src = src.replace(old, new)
    mod = types.ModuleType("fibre_path_kernel")
    exec(compile(src, "fibre_path_kernel", "exec"), mod.__dict__)
    return mod


def _patch(kernel, path):
    """The FOM with the prototype point loop; ``path``: sub-steps along the path."""
    from oomech.fom import forms, problem, zona_kernel

    stash = {}
    evaluate = problem.CellProblem._evaluate

    def patched(self, x, state, time, jacobian, s_guess=None, element_residuals=False):
        zp = self.spaces.zp
        nf = self.families.n
        Fn = forms.deformation_gradient(zp.Bu, state.x[zp.udofs])[1].reshape(-1, 3, 3)
        M = self.M.reshape(-1, nf, 3)
        C = np.einsum("nki,nkj->nij", Fn, Fn)
        stash["lam2_n"] = np.ascontiguousarray(np.einsum("nfi,nij,nfj->nf", M, C, M))
        return evaluate(self, x, state, time, jacobian, s_guess, element_residuals)

    def response(law, F, M, w, paired, s_n, dt, rtol, maxiter, s_guess=None):
        n, nf = s_n.shape
        out = (np.empty((n, 3, 3)), np.empty((n, 3, 3)), np.empty((n, 3, 3)), np.empty((n, 6, 6)),
               np.empty((n, 3, 3, 3, 3)), np.empty((n, nf)), np.empty(n, dtype=np.bool_), np.zeros(n, dtype=np.int64))
        mat = np.array([law.phi, law.q, law.c0, law.c1, law.c2, law.c3, law.c_f, law.c_fd,
                        law.nu if np.isfinite(law.nu) else 1.0, law.beta, float(law.N), law.c_U, law.xi_U])
        l2 = stash.get("lam2_n")
        on = path and l2 is not None and l2.shape == (n, nf)
        c = np.ascontiguousarray
        kernel.kernel(c(F, dtype=float), c(M, dtype=float), c(w, dtype=float), bool(paired), c(s_n, dtype=float),
                      c(s_n if s_guess is None else s_guess, dtype=float), s_guess is not None, float(dt),
                      int(law.substeps(dt)), bool(law._viscous(dt)), bool(law.implicit_x()), mat, float(rtol),
                      int(maxiter), zona_kernel._VI, zona_kernel._VJ, zona_kernel._FULL, *out,
                      l2 if on else np.ones((n, nf)), on)
        return out

    problem.CellProblem._evaluate = patched
    zona_kernel.response = response


def main(argv=None):
    from oomech import io

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", default="all")
    ap.add_argument("--out", default="benchmarks/studies/fibre_path.json")
    a = ap.parse_args(argv)
    names = list(VARIANTS) if a.variants == "all" else a.variants.split(",")
    kernel = _prototype()
    rows = {}
    for name in names:
        point, curve, path, changes = VARIANTS[name]
        case, protocol = curve.split(":")
        _patch(kernel, path)
        tab = CANDIDATE | changes
        ref, _ = fc.load_reference(point, case, protocol)
        ds, cpu = fc._run(case, protocol, fc.POINTS[point], mesh="graded", solver=tab)
        rows[name] = fc._diff(fc._curves(ds), ref) | {
            "point": point, "curve": curve, "along_the_path": path, "solver": tab, "cpu_s": cpu,
            "steps": int(ds.step_time.size - 1),
            "newton_iterations_per_step": float(ds.attrs["newton_iterations_per_step"])}
        print(name, {k: v for k, v in rows[name].items() if k != "solver"}, flush=True)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    io.write_json({"question": __doc__.splitlines()[0], "command": "python benchmarks/studies/fibre_path.py",
                   "commit": commit, "date": datetime.datetime.now().isoformat(timespec="seconds"),
                   "machine": f"{platform.node()} ({platform.machine()}, {os.cpu_count()} cores)",
                   "mesh": "graded", "variants": rows}, a.out)


if __name__ == "__main__":
    main()
