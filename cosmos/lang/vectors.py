r"""The compiler's arithmetic: 3-vectors, quaternions and rotations as tuples of floats.

The compiler works on a handful of small vectors per statement (a target, an offset, an
orientation), where numpy's per-call cost (about 1 µs an operation) is most of the work and
its import (0.1-0.2 s) would be most of `cosmos check`'s start-up. So constants are tuples of
floats here, and these functions do on them what :mod:`cosmos.control.orientation` does on
arrays for the run time, with the same formulas (the tests compare the two); numpy is loaded
only when a plan is run.

A vector is a tuple of floats; a rotation matrix a tuple of three rows; a quaternion is
``(w, x, y, z)``, ``w`` the scalar part.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

Vec = tuple[float, ...]
Matrix = tuple[Vec, Vec, Vec]


def add(a: Sequence[float], b: Sequence[float]) -> Vec:
    """``a + b`` component by component."""
    return tuple([x + y for x, y in zip(a, b, strict=True)])


def sub(a: Sequence[float], b: Sequence[float]) -> Vec:
    """``a - b`` component by component."""
    return tuple([x - y for x, y in zip(a, b, strict=True)])


def scale(a: Sequence[float], k: float) -> Vec:
    """``k a``."""
    return tuple([k * x for x in a])


def norm(a: Sequence[float]) -> float:
    """The Euclidean length of ``a``, without overflow for components near 1e308."""
    return math.hypot(*a)


def largest(a: Sequence[float]) -> float:
    """The largest magnitude of ``a``'s components (0 for no components)."""
    return max(map(abs, a), default=0.0)


def finite(a: Sequence[float]) -> bool:
    """Whether every component of ``a`` is finite."""
    return all(map(math.isfinite, a))


def unit(a: Sequence[float]) -> Vec:
    """``a`` scaled to unit length; ``a`` is finite and not zero.

    By way of its largest component (no overflow, no underflow), as the compiler did with
    numpy: ``v / np.linalg.norm(v)`` for ``v = a / max|a|``.
    """
    big = largest(a)
    scaled = [x / big for x in a]
    length = math.sqrt(sum([x * x for x in scaled]))
    return tuple([x / length for x in scaled])


def matrix_vector(m: Sequence[Sequence[float]], v: Sequence[float]) -> Vec:
    """``m @ v`` for a (3, 3) matrix and a 3-vector."""
    v0, v1, v2 = v
    return tuple([r[0] * v0 + r[1] * v1 + r[2] * v2 for r in m])


def quat_from_rpy(roll: float, pitch: float, yaw: float) -> Vec:
    """Quaternion of ``R = Rz(yaw) Ry(pitch) Rx(roll)`` [rad], ``w >= 0``.

    As :func:`cosmos.control.orientation.quat_from_rpy`.
    """
    cr, cp, cy = math.cos(0.5 * roll), math.cos(0.5 * pitch), math.cos(0.5 * yaw)
    sr, sp, sy = math.sin(0.5 * roll), math.sin(0.5 * pitch), math.sin(0.5 * yaw)
    q = (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
         cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)
    return q if q[0] >= 0.0 else tuple([-c for c in q])


def matrix_from_quat(q: Sequence[float]) -> Matrix:
    """Rotation matrix (three rows) of a unit quaternion ``(w, x, y, z)``.

    As :func:`cosmos.control.orientation.matrix_from_quat`.
    """
    w, x, y, z = (float(c) for c in q)
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def quat_from_matrix(m: Sequence[Sequence[float]]) -> Vec:
    """Unit quaternion ``(w, x, y, z)``, ``w >= 0``, of a rotation matrix (Shepperd's method).

    As :func:`cosmos.control.orientation.quat_from_matrix`.
    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = m
    trace = r00 + r11 + r22
    if trace > 0.0:
        r = math.sqrt(1.0 + trace)
        s = 0.5 / r
        q = (0.5 * r, (r21 - r12) * s, (r02 - r20) * s, (r10 - r01) * s)
    elif r00 >= r11 and r00 >= r22:
        r = math.sqrt(1.0 + r00 - r11 - r22)
        s = 0.5 / r
        q = ((r21 - r12) * s, 0.5 * r, (r01 + r10) * s, (r02 + r20) * s)
    elif r11 >= r22:
        r = math.sqrt(1.0 + r11 - r00 - r22)
        s = 0.5 / r
        q = ((r02 - r20) * s, (r01 + r10) * s, 0.5 * r, (r12 + r21) * s)
    else:
        r = math.sqrt(1.0 + r22 - r00 - r11)
        s = 0.5 / r
        q = ((r10 - r01) * s, (r02 + r20) * s, (r12 + r21) * s, 0.5 * r)
    length = math.sqrt(sum([c * c for c in q]))
    sign = 1.0 if q[0] / length >= 0.0 else -1.0
    return tuple([sign * c / length for c in q])
