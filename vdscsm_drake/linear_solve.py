"""``cholesky_solve_into``: the small symmetric positive definite solve of the kernels
(the damped least squares of Whitney's IK, the Newton step of forward statics)."""

import numpy as np

from vdscsm_drake.compiled import kernel


@kernel
def cholesky_solve_into(A, b, x):
    """x = A^-1 b for a symmetric positive definite A, of which the lower triangle is
    read and overwritten by its Cholesky factor L (A = L L^T). Returns False, leaving x
    unset, if a pivot is not positive (A is not positive definite in floating point)."""
    n = b.size
    for j in range(n):
        pivot = A[j, j]
        for k in range(j):
            pivot -= A[j, k] * A[j, k]
        if not pivot > 0.0:
            return False
        A[j, j] = np.sqrt(pivot)
        for i in range(j + 1, n):
            total = A[i, j]
            for k in range(j):
                total -= A[i, k] * A[j, k]
            A[i, j] = total / A[j, j]
    for i in range(n):  # L y = b
        total = b[i]
        for k in range(i):
            total -= A[i, k] * x[k]
        x[i] = total / A[i, i]
    for i in range(n - 1, -1, -1):  # L^T x = y
        total = x[i]
        for k in range(i + 1, n):
            total -= A[k, i] * x[k]
        x[i] = total / A[i, i]
    return True
