"""Small dense linear algebra for the compiled kernels: Cholesky, solves, a capped inverse.

The matrices of a servo tick are 6x6 or smaller; written out as loops they cost a fraction of
a microsecond, where a LAPACK call through NumPy costs several. The factorisation and the
solves are inlined where they are called, so that a caller's known sizes (6 joints) reach
their loops.
"""

from __future__ import annotations

import math

import numpy as np

from cosmos._compiled import numba


@numba.njit(cache=True, nogil=True, inline="always")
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


@numba.njit(cache=True, nogil=True, inline="always")
def lower_solve(L, n, B, ncols, X):
    """Solve L X = B (L lower triangular, n x n) for the first ncols columns of B into X."""
    for c in range(ncols):
        for i in range(n):
            s = B[i, c]
            for k in range(i):
                s -= L[i, k] * X[k, c]
            X[i, c] = s / L[i, i]


@numba.njit(cache=True, nogil=True, inline="always")
def cholesky_solve(L, n, B, ncols, X):
    """Solve (L L^T) X = B for the first ncols columns of B (n x ncols) into X."""
    lower_solve(L, n, B, ncols, X)
    for c in range(ncols):
        for i in range(n - 1, -1, -1):
            s = X[i, c]
            for k in range(i + 1, n):
                s -= L[k, i] * X[k, c]
            X[i, c] = s / L[i, i]


@numba.njit(cache=True, nogil=True, inline="always")
def cholesky_solve_vector(L, n, b, x):
    """Solve (L L^T) x = b for vectors ``b``, ``x`` (n,) (they may be the same array)."""
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]


@numba.njit(cache=True, nogil=True, inline="always")
def capped_inverse(S, m, max_inertia, out):
    """The inverse of ``S`` (m, m), its eigenvalues capped at ``max_inertia``; True if capped.

    ``S`` is symmetric positive semi-definite; the inverse is written into ``out``.
    A Cholesky inverse is tried first and kept when a bound on its largest eigenvalue (the
    Frobenius norm, or Gershgorin's largest row sum) is under the cap: then it is exact and no
    eigenvalue exceeds the cap. Otherwise the eigen-decomposition caps the eigenvalues.
    """
    return capped_inverse_into(S, m, max_inertia, out, np.empty((m, m)), np.empty((m, m)),
                               np.empty((m, m)))


@numba.njit(cache=True, nogil=True, inline="always")
def capped_inverse_into(S, m, max_inertia, out, L, a, V):
    """:func:`capped_inverse` with no allocation: ``L``, ``a``, ``V`` (m, m) its scratch.

    ``L`` holds the Cholesky factor, ``a`` and ``V`` the eigen-decomposition when it runs.
    """
    if cholesky(S, m, L):
        for i in range(m):  # solve L L^T X = I in place in out
            for j in range(m):
                out[i, j] = 1.0 if i == j else 0.0
        cholesky_solve(L, m, out, m, out)
        if _under_cap(out, m, max_inertia):
            return False
    return _eigen_capped(S, m, max_inertia, out, a, V)


@numba.njit(cache=True, nogil=True)
def capped_inverse3(S, max_inertia, out, a, V):
    """:func:`capped_inverse` of a 3x3 ``S``, with no allocation: ``a``, ``V`` (3, 3) scratch.

    The inverse is the adjugate over the determinant when ``S`` is positive definite
    (Sylvester's criterion) and under the cap. Near a singularity, where one eigenvalue
    alone is under the cap's (a point that a link moves in two directions only), that
    eigenvalue is raised to it along its eigenvector and the result inverted the same way;
    otherwise (two capped, or eigenvalues too close to tell the vector) the eigenvalues are
    capped as in :func:`capped_inverse`.
    """
    if _adjugate_inverse(S, out) and _under_cap(out, 3, max_inertia):
        return False
    floor = 1.0 / max_inertia
    low, middle = _two_smallest_eigenvalues3(S)
    if low < floor <= middle and middle - low > 1e-6 * (abs(middle) + floor):
        # S + (floor - low) v v^T has the eigenvalue floor where S has low, the others kept.
        vx, vy, vz = _eigenvector3(S, low)
        raise_by = floor - low
        s00, s01, s02, s11, s12, s22 = _symmetric3(S)
        a[0, 0], a[0, 1], a[0, 2] = s00 + raise_by * vx * vx, s01 + raise_by * vx * vy, \
            s02 + raise_by * vx * vz
        a[1, 1], a[1, 2], a[2, 2] = s11 + raise_by * vy * vy, s12 + raise_by * vy * vz, \
            s22 + raise_by * vz * vz
        a[1, 0], a[2, 0], a[2, 1] = a[0, 1], a[0, 2], a[1, 2]
        if _adjugate_inverse(a, out):
            return True
    return _eigen_capped(S, 3, max_inertia, out, a, V)


@numba.njit(cache=True, nogil=True, inline="always")
def _symmetric3(S):
    """The six entries (00, 01, 02, 11, 12, 22) of the symmetric part of a 3x3 ``S``."""
    return (S[0, 0], 0.5 * (S[0, 1] + S[1, 0]), 0.5 * (S[0, 2] + S[2, 0]), S[1, 1],
            0.5 * (S[1, 2] + S[2, 1]), S[2, 2])


@numba.njit(cache=True, nogil=True, inline="always")
def _adjugate_inverse(S, out):
    """The inverse of a symmetric 3x3 ``S`` into ``out`` if it is positive definite, else False."""
    s00, s01, s02, s11, s12, s22 = _symmetric3(S)
    c00 = s11 * s22 - s12 * s12
    c01 = s02 * s12 - s01 * s22
    c02 = s01 * s12 - s02 * s11
    det = s00 * c00 + s01 * c01 + s02 * c02
    scale = max(abs(s00), abs(s11), abs(s22))
    if not (s00 > 0.0 and s00 * s11 - s01 * s01 > 0.0 and det > 1e-12 * scale * scale * scale):
        return False
    c11 = s00 * s22 - s02 * s02
    c12 = s01 * s02 - s00 * s12
    c22 = s00 * s11 - s01 * s01
    out[0, 0], out[0, 1], out[0, 2] = c00 / det, c01 / det, c02 / det
    out[1, 0], out[1, 1], out[1, 2] = c01 / det, c11 / det, c12 / det
    out[2, 0], out[2, 1], out[2, 2] = c02 / det, c12 / det, c22 / det
    return True


@numba.njit(cache=True, nogil=True, inline="always")
def _two_smallest_eigenvalues3(S):
    """The two smallest eigenvalues of a symmetric 3x3 ``S`` (closed form, trigonometric)."""
    s00, s01, s02, s11, s12, s22 = _symmetric3(S)
    off = s01 * s01 + s02 * s02 + s12 * s12
    mean = (s00 + s11 + s22) / 3.0
    d0, d1, d2 = s00 - mean, s11 - mean, s22 - mean
    spread = math.sqrt((d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * off) / 6.0)
    if spread == 0.0:
        return mean, mean
    # det((S - mean I) / spread) / 2 = cos(3 phi)
    det = (d0 * (d1 * d2 - s12 * s12) - s01 * (s01 * d2 - s12 * s02)
           + s02 * (s01 * s12 - d1 * s02))
    r = min(max(0.5 * det / (spread * spread * spread), -1.0), 1.0)
    phi = math.acos(r) / 3.0
    largest = mean + 2.0 * spread * math.cos(phi)
    smallest = mean + 2.0 * spread * math.cos(phi + 2.0 * math.pi / 3.0)
    return smallest, 3.0 * mean - largest - smallest


@numba.njit(cache=True, nogil=True, inline="always")
def _eigenvector3(S, value):
    """A unit eigenvector of a symmetric 3x3 ``S`` for its simple eigenvalue ``value``.

    The cross product of two rows of ``S - value I`` (both orthogonal to it), the largest of
    the three pairs.
    """
    s00, s01, s02, s11, s12, s22 = _symmetric3(S)
    r0 = (s00 - value, s01, s02)
    r1 = (s01, s11 - value, s12)
    r2 = (s02, s12, s22 - value)
    best, bx, by, bz = -1.0, 0.0, 0.0, 0.0
    for u, v in ((r0, r1), (r0, r2), (r1, r2)):
        cx = u[1] * v[2] - u[2] * v[1]
        cy = u[2] * v[0] - u[0] * v[2]
        cz = u[0] * v[1] - u[1] * v[0]
        size = cx * cx + cy * cy + cz * cz
        if size > best:
            best, bx, by, bz = size, cx, cy, cz
    norm = math.sqrt(best)
    return bx / norm, by / norm, bz / norm


@numba.njit(cache=True, nogil=True, inline="always")
def _under_cap(inverse, m, max_inertia):
    """Whether a bound on the largest eigenvalue of ``inverse`` (m, m) is under the cap."""
    frobenius = 0.0
    rows = 0.0
    for i in range(m):
        row = 0.0
        for j in range(m):
            frobenius += inverse[i, j] * inverse[i, j]
            row += abs(inverse[i, j])
        rows = max(rows, row)
    return min(math.sqrt(frobenius), rows) <= max_inertia


@numba.njit(cache=True, nogil=True)
def _eigen_capped(S, m, max_inertia, out, a, V):
    """The inverse of ``S`` with its eigenvalues capped, by Jacobi rotations into ``a``, ``V``."""
    eigh_into(S, m, a, V)
    capped = False
    for i in range(m):
        if a[i, i] < 1.0 / max_inertia:
            capped = True
        inertia = 1.0 / max(a[i, i], 1.0 / max_inertia)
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
    """Eigenvalues (m,) and eigenvectors (columns of (m, m)) of the symmetric ``S[:m, :m]``."""
    a = np.empty((m, m))
    V = np.empty((m, m))
    eigh_into(S, m, a, V)
    values = np.empty(m)
    for i in range(m):
        values[i] = a[i, i]
    return values, V


@numba.njit(cache=True, nogil=True)
def eigh_into(S, m, a, V):
    """Eigenvalues (m,) and eigenvectors (columns of (m, m)) of the symmetric ``S[:m, :m]``.

    Into ``a`` (its diagonal: the eigenvalues) and ``V`` (m, m), given. Cyclic Jacobi
    rotations: for the 3x3 and 6x6 matrices of a tick they converge in a few sweeps, where
    LAPACK through NumPy costs tens of microseconds.
    """
    for i in range(m):
        for j in range(m):
            V[i, j] = 1.0 if i == j else 0.0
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


@numba.njit(cache=True, nogil=True, inline="always")
def _satisfies(rows, count, d, x, y, tol):
    """Whether ``(x, y)`` (``y`` unused if ``d`` is 1) meets every row of :func:`least_norm`."""
    for i in range(count):
        s = rows[0, i] * x + (rows[1, i] * y if d == 2 else 0.0)
        if s > rows[2, i] + tol:
            return False
    return True


@numba.njit(cache=True, nogil=True)
def least_norm(rows, count, d, c, tol=1e-9):
    r"""The least-norm point of a polygon (or an interval), into ``c``; False if it is empty.

    .. math:: c = \arg\min |c|^2 \quad \text{subject to} \quad a_i \cdot c \le b_i,
        \quad i < \text{count}

    with ``rows[0, i], rows[1, i]`` the two components of :math:`a_i` (only the first for
    ``d`` = 1) and ``rows[2, i]`` :math:`b_i`, each row of about unit size (``tol`` is the
    slack allowed). Where the origin is outside, the least-norm point lies on a constraint
    that the origin breaks (at it, :math:`|c|^2 = -\sum_i \lambda_i b_i`, :math:`\lambda_i
    \ge 0` on the active ones): it is either the projection of the origin onto such a
    constraint's line or the vertex of such a line with another; each candidate is checked
    against every row, and the nearest kept. Up to :math:`N` projections and :math:`N^2`
    vertices of :math:`N` checks each: a few microseconds for the 24 rows of a six-joint arm.

    Args:
        rows: (3, >= count): the constraints' rows, as above.
        count: how many constraints.
        d: the dimension, 1 or 2.
        c: output (>= d,).
        tol: the slack of the checks.
    """
    c[0] = 0.0
    if d == 2:
        c[1] = 0.0
    if _satisfies(rows, count, d, 0.0, 0.0, 0.0):
        return True
    best, bx, by = math.inf, 0.0, 0.0
    for i in range(count):
        b = rows[2, i]
        if not b < 0.0:
            continue
        ax = rows[0, i]
        ay = rows[1, i] if d == 2 else 0.0
        aa = ax * ax + ay * ay
        if aa == 0.0:
            return False  # 0 <= b, broken whatever c is
        t = b / aa
        x, y = t * ax, t * ay
        if x * x + y * y < best and _satisfies(rows, count, d, x, y, tol):
            best, bx, by = x * x + y * y, x, y
    if d == 2:
        for i in range(count):
            bi = rows[2, i]
            if not bi < 0.0:
                continue
            ax, ay = rows[0, i], rows[1, i]
            for j in range(count):
                bj = rows[2, j]
                if j == i or (bj < 0.0 and j < i):  # (a pair of broken ones: once)
                    continue
                ux, uy = rows[0, j], rows[1, j]
                det = ax * uy - ay * ux
                if abs(det) <= 1e-12 * math.sqrt((ax * ax + ay * ay) * (ux * ux + uy * uy)):
                    continue
                x = (bi * uy - bj * ay) / det
                y = (ax * bj - ux * bi) / det
                if x * x + y * y < best and _satisfies(rows, count, d, x, y, tol):
                    best, bx, by = x * x + y * y, x, y
    if best == math.inf:
        return False
    c[0] = bx
    if d == 2:
        c[1] = by
    return True
