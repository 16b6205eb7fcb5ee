r"""Orientation by Euler parameters (unit quaternions) and the angular error vector.

Quaternions are stored as ``(w, x, y, z)`` with ``w`` the scalar part, the order the language
uses. No minimal representation is used anywhere, so no orientation is a singularity of
representation (section 3 of the paper): interpolation, errors and rates are all computed
from Euler parameters.

The angular error between a current orientation :math:`R` and a desired one :math:`R_d` is the
rotation vector of :math:`R R_d^T` (base frame), taken on the shortest arc:

.. math:: \delta\theta = 2\,\operatorname{atan2}(\lVert \epsilon \rVert, \eta)\,
          \frac{\epsilon}{\lVert\epsilon\rVert},
          \quad (\eta, \epsilon) = \pm\, q \otimes q_d^{*},\ \eta \ge 0

The conversions and products are Pinocchio's; the servo tick's compiled kernels
(:mod:`cosmos.control._law`) do the quaternion of the tool's rotation and this error vector
themselves, as compiled code cannot call Pinocchio.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from cosmos import _checks
from cosmos.errors import ArgumentError


def quat_from_matrix(rotation: npt.ArrayLike) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` of a rotation matrix (3, 3), with ``w >= 0``.

    Pinocchio's (Eigen's) conversion: the largest of the four squared components is taken
    from the diagonal, the others from the off-diagonal terms (Shepperd's method), so that no
    rotation loses precision.
    """
    x, y, z, w = pin.Quaternion(np.asarray(rotation, dtype=float)).normalized().coeffs()
    return np.array([w, x, y, z] if w >= 0.0 else [-w, -x, -y, -z])


def matrix_from_quat(quat: npt.ArrayLike) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion ``(w, x, y, z)``."""
    w, x, y, z = np.asarray(quat, dtype=float).tolist()
    return pin.Quaternion(w, x, y, z).toRotationMatrix()


def normalize_quat(quat: npt.ArrayLike, name: str = "quaternion") -> np.ndarray:
    """Return ``quat`` (4,) scaled to unit length; a zero quaternion is an ArgumentError."""
    q = _checks.vector(name, quat, 4)
    norm = float(np.linalg.norm(q))
    if norm < 1e-9:
        raise ArgumentError(name, "a quaternion of non-zero length (w, x, y, z)", f"{q.tolist()}")
    return q / norm


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a ⊗ b`` of two quaternions ``(w, x, y, z)``."""
    x, y, z, w = (pin.Quaternion(*a) * pin.Quaternion(*b)).coeffs()
    return np.array([w, x, y, z])


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate (inverse of a unit quaternion) ``(w, -x, -y, -z)``."""
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_from_rotation_vector(rotvec: npt.ArrayLike) -> np.ndarray:
    """Unit quaternion of the rotation ``theta * u`` given as a rotation vector (3,) [rad]."""
    return quat_from_matrix(pin.exp3(np.asarray(rotvec, dtype=float)))


def quat_from_axis_angle(axis: npt.ArrayLike, angle: float) -> np.ndarray:
    """Unit quaternion of a rotation by ``angle`` [rad] about ``axis`` (3,), any non-zero length."""
    u = _checks.direction("axis", axis)
    return quat_from_rotation_vector(u * float(angle))


def rotation_vector(q: np.ndarray) -> np.ndarray:
    """Rotation vector ``theta * u`` (3,) [rad] of a unit quaternion, on the shortest arc.

    Pinocchio's logarithm of the rotation: ``0 <= theta <= pi``, whatever the quaternion's sign.
    """
    return pin.log3(matrix_from_quat(q))


def orientation_error(q_current: np.ndarray, q_desired: np.ndarray) -> np.ndarray:
    """Angular error vector (3,) [rad], base frame: the rotation vector of ``R R_d^T``.

    Zero when the orientations agree; for a rotation by ``theta`` about ``u`` from the
    desired to the current orientation it is ``theta * u`` with ``0 <= theta <= pi``.
    """
    return rotation_vector(quat_multiply(q_current, quat_conjugate(q_desired)))


def quat_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Quaternion of ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (fixed base axes x, y, z; URDF) [rad]."""
    return quat_from_matrix(pin.rpy.rpyToMatrix(float(roll), float(pitch), float(yaw)))


def rpy_from_quat(q: npt.ArrayLike) -> np.ndarray:
    """``(roll, pitch, yaw)`` [rad] of a quaternion, inverse of :func:`quat_from_rpy`.

    Pitch is in [-pi/2, pi/2]; at pitch = +-pi/2 (where roll and yaw turn about one axis)
    the roll is reported as 0 and the yaw carries the whole turn (Pinocchio's
    ``matrixToRpy`` splits it between them).
    """
    R = matrix_from_quat(q)
    if math.hypot(R[0, 0], R[1, 0]) < 1e-9:
        pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
        return np.array([0.0, pitch, math.atan2(-R[0, 1], R[1, 1])])
    return pin.rpy.matrixToRpy(R)
