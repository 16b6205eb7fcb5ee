"""Small dense linear algebra for the compiled kernels: Cholesky, solves, a capped inverse.

The matrices of a servo tick are 6x6 or smaller; written out as loops they cost a fraction of
a microsecond, where a LAPACK call through NumPy costs several.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def cholesky(M, m, L):
    """Lower Cholesky factor of the leading m x m block of M into L; False if not positive."""
    for j in range(m):
        s = M[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, m):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d
        for i in range(j):
            L[i, j] = 0.0
    return True


@numba.njit(cache=True, nogil=True)
def cholesky_solve(L, n, B, ncols, X):
    """Solve (L L^T) X = B for the first ncols columns of B (n x ncols) into X."""
    for c in range(ncols):
        for i in range(n):
            s = B[i, c]
            for k in range(i):
                s -= L[i, k] * X[k, c]
            X[i, c] = s / L[i, i]
        for i in range(n - 1, -1, -1):
            s = X[i, c]
            for k in range(i + 1, n):
                s -= L[k, i] * X[k, c]
            X[i, c] = s / L[i, i]


@numba.njit(cache=True, nogil=True)
def capped_inverse(S, m, max_inertia, out):
    """The inverse of ``S`` (m, m), its eigenvalues capped at ``max_inertia``; True if capped.

    ``S`` is symmetric positive semi-definite; the inverse is written into ``out``.
    A Cholesky inverse is tried first and kept when a bound on its largest eigenvalue (the
    Frobenius norm, or Gershgorin's largest row sum) is under the cap: then it is exact and no
    eigenvalue exceeds the cap. Otherwise the eigen-decomposition caps the eigenvalues.
    """
    LS = np.empty((m, m))
    if cholesky(S, m, LS):
        cholesky_solve(LS, m, np.eye(m), m, out)
        frobenius = 0.0
        rows = 0.0
        for i in range(m):
            row = 0.0
            for j in range(m):
                frobenius += out[i, j] * out[i, j]
                row += abs(out[i, j])
            rows = max(rows, row)
        if min(math.sqrt(frobenius), rows) <= max_inertia:
            return False
    sigma, V = eigh(S, m)
    capped = False
    for i in range(m):
        if sigma[i] < 1.0 / max_inertia:
            capped = True
        inertia = 1.0 / max(sigma[i], 1.0 / max_inertia)
        for j in range(m):
            V[j, i] *= math.sqrt(inertia)
    for i in range(m):
        for j in range(m):
            s = 0.0
            for k in range(m):
                s += V[i, k] * V[j, k]
            out[i, j] = s
    return capped


@numba.njit(cache=True, nogil=True)
def eigh(S, m):
    """Eigenvalues (m,) and eigenvectors (columns of (m, m)) of the symmetric ``S[:m, :m]``.

    Cyclic Jacobi rotations: for the 3x3 and 6x6 matrices of a tick they converge in a few
    sweeps, with no allocation beyond the results, where LAPACK through NumPy costs tens of
    microseconds.
    """
    a = np.empty((m, m))
    V = np.zeros((m, m))
    for i in range(m):
        V[i, i] = 1.0
        for j in range(m):
            a[i, j] = 0.5 * (S[i, j] + S[j, i])
    scale = 0.0
    for i in range(m):
        for j in range(m):
            scale += a[i, j] * a[i, j]
    for _ in range(50):
        off = 0.0
        for i in range(m):
            for j in range(i + 1, m):
                off += a[i, j] * a[i, j]
        if off <= 1e-30 * scale or off == 0.0:
            break
        for p in range(m):
            for q in range(p + 1, m):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(m):  # a = J^T a J, with J the rotation in the (p, q) plane
                    akp, akq = a[k, p], a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(m):
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
                for k in range(m):
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq
    values = np.empty(m)
    for i in range(m):
        values[i] = a[i, i]
    return values, V
