"""numba-compiled point loop of the ooplasm's isochoric neo-Hookean stress and tangent
(the same formulas as :meth:`oomech.fom.ooplasm.Ooplasm.deviatoric`, its reference);
imported only when the compiled path is used. Cached on disk next to this file."""
import numpy as np
from numba import njit

from oomech.fom._jit_tensors import cofactor_scaled, det3


@njit(cache=True, nogil=True)
def deviatoric(F, c, P_out, A_out):
    Fit = np.empty((3, 3))
    for pt in range(F.shape[0]):
        f = F[pt]
        J = det3(f)
        cofactor_scaled(f, 1.0 / J, Fit)            # F^{-T}
        I1 = 0.0
        for i in range(3):
            for j in range(3):
                I1 += f[i, j] * f[i, j]
        a = c * J ** (-2.0 / 3.0)
        for i in range(3):
            for j in range(3):
                P_out[pt, i, j] = a * (f[i, j] - I1 / 3.0 * Fit[i, j])
        for i in range(3):
            for Jj in range(3):
                for k in range(3):
                    for L in range(3):
                        v = (-2.0 / 3.0 * (f[i, Jj] * Fit[k, L] + Fit[i, Jj] * f[k, L])
                             + (2.0 / 9.0) * I1 * Fit[i, Jj] * Fit[k, L]
                             + (1.0 / 3.0) * I1 * Fit[i, L] * Fit[k, Jj])
                        if i == k and Jj == L:
                            v += 1.0
                        A_out[pt, i, Jj, k, L] = a * v
