"""3x3 helpers of the compiled point loops (numba; cached on disk next to this file).

numba's on-disk cache of the kernels that call these does not notice edits here: after
changing this file, delete fom/__pycache__/*.nbi and *.nbc (a fresh clone has none)."""
from numba import njit


@njit(cache=True, nogil=True, error_model="numpy")
def det3(A):
    return (A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1])
            - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
            + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]))


@njit(cache=True, nogil=True, error_model="numpy")
def cofactor_scaled(A, s, out):
    """out = cof(A) * s, with cof A = det(A) A^{-T} (s = 1/det A gives A^{-T})."""
    out[0, 0] = (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]) * s
    out[0, 1] = (A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]) * s
    out[0, 2] = (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]) * s
    out[1, 0] = (A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]) * s
    out[1, 1] = (A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]) * s
    out[1, 2] = (A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]) * s
    out[2, 0] = (A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]) * s
    out[2, 1] = (A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]) * s
    out[2, 2] = (A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]) * s
