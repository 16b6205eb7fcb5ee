r"""Set-point generation: straight lines in operational space and joint-space moves.

A Cartesian move goes along the straight line from :math:`p_0` to :math:`p_1` and turns on the
shortest arc from :math:`q_0` to :math:`q_1`, both following the quintic time profile

.. math:: s(\tau) = 10\tau^3 - 15\tau^4 + 6\tau^5, \quad \tau = t / T

which has zero velocity and acceleration at both ends. With the relative rotation
:math:`q_1 \otimes q_0^{*} = \exp(\tfrac12 \theta u)` (base frame), the set-point is

.. math::
    p_d = p_0 + s\,(p_1 - p_0),\quad q_d = \exp(\tfrac12 s\theta u) \otimes q_0,\quad
    \omega_d = \dot s\,\theta u,\quad \dot\omega_d = \ddot s\,\theta u

The samples for the servo ticks are computed as arrays, :data:`CHUNK` ticks at a time as the
move goes (:func:`chunks`), so a long move costs no more memory than a short one; the servo
loop only copies one row per tick.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Protocol, Self

import numpy as np
import numpy.typing as npt

from cosmos import _checks
from cosmos.control import orientation as ori
from cosmos.control import setpoint as sp
from cosmos.control.setpoint import CARTESIAN_SIZE
from cosmos.errors import ArgumentError
from cosmos.plan.plan import PROFILE_PEAK as PROFILE_PEAK  # (its home: the plan's limits)


def quintic(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""The quintic profile :math:`s(\tau)` and its derivatives in :math:`\tau` on [0, 1]."""
    tau = np.clip(tau, 0.0, 1.0)
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    return s, ds, dds


#: Servo ticks whose set-points are computed at once.
CHUNK = 4096


def tick_count(duration: float, rate: float) -> int:
    """How many servo ticks at ``rate`` [Hz] a move of ``duration`` [s] has, both ends in."""
    return int(round(duration * rate)) + 1


def instants(duration: float, rate: float, first: int = 0, count: int | None = None
             ) -> np.ndarray:
    """The servo ticks' times [s] at ``rate`` [Hz] from 0 to ``duration`` [s] inclusive.

    With ``first`` and ``count``, only those ticks (fewer at the end of the move).
    """
    total = tick_count(duration, rate)
    stop = total if count is None else min(total, first + count)
    return np.arange(first, stop) / rate


class Sampled(Protocol):
    """A path or move whose set-points can be computed for a window of its ticks."""

    duration: float

    def samples(self, rate: float, first: int = 0, count: int | None = None) -> np.ndarray:
        """Set-points at ``rate`` [Hz] for ticks ``first`` to ``first + count``."""


def chunks(path: Sampled, rate: float) -> Iterator[np.ndarray]:
    """The set-points of a whole path at ``rate`` [Hz], :data:`CHUNK` ticks at a time."""
    for first in range(0, tick_count(path.duration, rate), CHUNK):
        yield path.samples(rate, first, CHUNK)


def profile(t: np.ndarray, duration: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The quintic profile of a move of ``duration`` [s] at times ``t`` [s]: s, ds/dt, d2s/dt2."""
    s, ds, dds = quintic(t / duration)
    return s, ds / duration, dds / duration**2


class CartesianLine:
    """A straight-line move of the tool point with the orientation on the shortest arc.

    Args:
        p0, p1: start and end positions (3,) [m], base frame.
        q0, q1: start and end orientations, unit quaternions (w, x, y, z).
        duration: time of the move [s] (> 0).
    """

    def __init__(self, p0: npt.ArrayLike, q0: npt.ArrayLike, p1: npt.ArrayLike,
                 q1: npt.ArrayLike, duration: float) -> None:
        self.p0 = _checks.vector("p0", p0, 3)
        self.p1 = _checks.vector("p1", p1, 3)
        self.q0 = ori.normalize_quat(q0, "q0")
        self.q1 = ori.normalize_quat(q1, "q1")
        self.duration = _checks.positive("duration", duration)
        # Rotation from q0 to q1 in the base frame, on the shortest arc.
        self.rotation = ori.rotation_vector(ori.quat_multiply(self.q1, ori.quat_conjugate(self.q0)))

    def samples(self, rate: float, first: int = 0, count: int | None = None) -> np.ndarray:
        """Set-point rows (N, 19) at ``rate`` [Hz] from t = 0 to t = duration inclusive.

        With ``first`` and ``count``, the rows of those ticks only.
        """
        return self.at(instants(self.duration, rate, first, count))

    def at(self, t: npt.ArrayLike) -> np.ndarray:
        """Set-point rows (len(t), 19) at the times ``t`` [s] (clamped to the move)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s, ds, dds = profile(t, self.duration)
        rows = np.zeros((t.size, CARTESIAN_SIZE))
        delta = self.p1 - self.p0
        rows[:, sp.POSITION] = self.p0 + s[:, None] * delta
        rows[:, sp.VELOCITY] = ds[:, None] * delta
        rows[:, sp.ACCELERATION] = dds[:, None] * delta
        theta = float(np.linalg.norm(self.rotation))
        if theta > 1e-12:
            axis = self.rotation / theta
            half = 0.5 * s * theta
            # q(s) = exp(s theta u / 2) (x) q0, written out for all s at once.
            rel = np.column_stack([np.cos(half), np.sin(half)[:, None] * axis])
            rows[:, sp.ORIENTATION] = _multiply_many(rel, self.q0)
            rows[:, sp.ANGULAR_VELOCITY] = (ds * theta)[:, None] * axis
            rows[:, sp.ANGULAR_ACCELERATION] = (dds * theta)[:, None] * axis
        else:
            rows[:, sp.ORIENTATION] = self.q1
        return rows


def _multiply_many(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products ``a[i] (x) b`` for quaternions a (N, 4) and b (4,)."""
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b
    return np.column_stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


class JointMove:
    """A joint-space move from ``q0`` to ``q1`` (n,) [rad] in ``duration`` [s], quintic in time."""

    def __init__(self, q0: npt.ArrayLike, q1: npt.ArrayLike, duration: float) -> None:
        self.q0 = np.array(q0, dtype=float)
        self.q1 = _checks.vector("q1", q1, self.q0.size)
        self.duration = _checks.positive("duration", duration)

    def samples(self, rate: float, first: int = 0, count: int | None = None) -> np.ndarray:
        """Joint set-points (N, 3, n): angle, rate, acceleration, from t = 0 to duration.

        With ``first`` and ``count``, those ticks only.
        """
        s, ds, dds = profile(instants(self.duration, rate, first, count), self.duration)
        delta = self.q1 - self.q0
        out = np.empty((s.size, 3, self.q0.size))
        out[:, 0] = self.q0 + s[:, None] * delta
        out[:, 1] = ds[:, None] * delta
        out[:, 2] = dds[:, None] * delta
        return out


class _ProfiledPath:
    """A curved path traversed on the quintic profile, its orientation turning alongside.

    Subclasses set ``_turn = (p0, q0, p1, q1)``, whose straight line carries the orientation
    (and the duration), and fill the position columns of :meth:`_profiled`'s rows.
    """

    _turn: tuple[np.ndarray, npt.ArrayLike, np.ndarray, npt.ArrayLike]
    orientation: CartesianLine
    duration: float

    def timed(self, duration: float) -> Self:
        """Traverse the same path in ``duration`` [s] from now on; returns itself."""
        self.orientation = CartesianLine(*self._turn, duration)
        self.duration = self.orientation.duration
        return self

    def _profiled(self, rate: float, first: int = 0, count: int | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Rows at ``rate`` [Hz], orientation filled in; the profile s, ds/dt, d2s/dt2 there.

        The derivatives are in time: [1/s] and [1/s^2]. With ``first`` and ``count``, the
        rows of those ticks only.
        """
        t = instants(self.duration, rate, first, count)
        return (self.orientation.at(t), *profile(t, self.duration))


class ViaPath(_ProfiledPath):
    r"""A move through intermediate points without stopping (MOVE TO ... VIA ...).

    The path is the natural cubic spline through the start, the via points and the goal,
    parameterised by the cumulative chord length :math:`u \in [0, U]`; it is traversed with
    :math:`u = U s(t/T)` (the quintic profile), so it starts and ends at rest and passes
    through every via point with a continuous velocity and acceleration. The orientation
    turns from ``q0`` to ``q1`` on the shortest arc with the same profile.

    Args:
        points: (k, 3) positions [m]: start, via points..., goal. Consecutive points must
            differ.
        q0, q1: start and goal orientations (w, x, y, z).
        duration: time of the move [s].
    """

    def __init__(self, points: npt.ArrayLike, q0: npt.ArrayLike, q1: npt.ArrayLike,
                 duration: float) -> None:
        from scipy.interpolate import CubicSpline

        self.points = np.array(points, dtype=float)
        chords = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        if self.points.ndim != 2 or self.points.shape[1] != 3 or len(self.points) < 2:
            raise ArgumentError("points", "at least two positions (k, 3)", f"{self.points.shape}")
        if np.any(chords < 1e-9):
            raise ArgumentError("points", "consecutive points that differ", "a repeated point")
        self.knots = np.concatenate([[0.0], np.cumsum(chords)])
        self.spline = CubicSpline(self.knots, self.points, bc_type="natural")
        self._turn = (self.points[0], q0, self.points[-1], q1)
        self.timed(duration)
        u = np.linspace(0.0, self.knots[-1], 400)
        speeds = np.linalg.norm(self.spline(u, 1), axis=1)
        self.length = float(np.sum(0.5 * (speeds[1:] + speeds[:-1]) * np.diff(u)))

    def samples(self, rate: float, first: int = 0, count: int | None = None) -> np.ndarray:
        """Set-point rows (N, 19) at ``rate`` [Hz] from t = 0 to t = duration inclusive.

        With ``first`` and ``count``, the rows of those ticks only.
        """
        rows, s, ds, dds = self._profiled(rate, first, count)
        U = self.knots[-1]
        u, du, ddu = U * s, U * ds, U * dds
        rows[:, sp.POSITION] = self.spline(u)
        tangent = self.spline(u, 1)
        rows[:, sp.VELOCITY] = tangent * du[:, None]
        rows[:, sp.ACCELERATION] = self.spline(u, 2) * (du**2)[:, None] + tangent * ddu[:, None]
        return rows


class ArcPath(_ProfiledPath):
    r"""A move along a circle's or a sphere's surface (MOVE TO while complying on one).

    From :math:`p_0` to :math:`p_1`, both at ``radius`` from ``centre``, the shortest arc of
    the great circle through them (of the circle itself, when ``normal`` gives its plane):

    .. math:: p(s) = c + r\,(\cos(s\theta)\,u_0 + \sin(s\theta)\,w)

    with :math:`u_0` towards :math:`p_0`, :math:`w` the unit vector of the arc's plane
    perpendicular to it and :math:`s` the quintic profile; the orientation turns from ``q0`` to
    ``q1`` with the same profile.
    """

    def __init__(self, centre: npt.ArrayLike, radius: float, p0: npt.ArrayLike,
                 p1: npt.ArrayLike, q0: npt.ArrayLike, q1: npt.ArrayLike, duration: float,
                 normal: npt.ArrayLike | None = None) -> None:
        self.centre = _checks.vector("centre", centre, 3)
        self.radius = _checks.positive("radius", radius)
        u0 = _checks.direction("p0 - centre", _checks.vector("p0", p0, 3) - self.centre)
        u1 = _checks.direction("p1 - centre", _checks.vector("p1", p1, 3) - self.centre)
        cos = float(np.clip(u0 @ u1, -1.0, 1.0))
        self.angle = math.acos(cos)
        if normal is not None:
            n = _checks.direction("normal", normal)
            w = np.cross(n, u0)
            if np.cross(u0, u1) @ n < 0.0:
                w = -w
        else:
            w = u1 - cos * u0
            if np.linalg.norm(w) < 1e-9:  # the same point, or opposite: any great circle
                w = np.cross(u0, [1.0, 0.0, 0.0] if abs(u0[0]) < 0.9 else [0.0, 1.0, 0.0])
        self.u0, self.w = u0, w / np.linalg.norm(w)
        self._turn = (self.centre + self.radius * u0, q0, self.centre + self.radius * u1, q1)
        self.timed(duration)
        self.length = self.radius * self.angle

    def samples(self, rate: float, first: int = 0, count: int | None = None) -> np.ndarray:
        """Set-point rows (N, 19) at ``rate`` [Hz] from t = 0 to t = duration inclusive.

        With ``first`` and ``count``, the rows of those ticks only.
        """
        rows, s, ds, dds = self._profiled(rate, first, count)
        r, theta = self.radius, self.angle
        phi, dphi, ddphi = theta * s, theta * ds, theta * dds
        cos, sin = np.cos(phi)[:, None], np.sin(phi)[:, None]
        radial = cos * self.u0 + sin * self.w
        along = -sin * self.u0 + cos * self.w
        rows[:, sp.POSITION] = self.centre + r * radial
        rows[:, sp.VELOCITY] = r * dphi[:, None] * along
        rows[:, sp.ACCELERATION] = r * ddphi[:, None] * along - r * (dphi**2)[:, None] * radial
        return rows
